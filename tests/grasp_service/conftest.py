import pytest

from meshing.friction_mesh import FrictionMesh
from tests.grasp_service.friction_meshes import two_material_box


@pytest.fixture
def box_mesh() -> FrictionMesh:
    return two_material_box()
