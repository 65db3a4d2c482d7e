"""The patch torsion model through the planner, the request and its schema."""

import numpy as np
import pytest
import trimesh

from grasp_service.planner import plan
from grasp_service.schema import ErrorCode, Limits, ServiceError, decode_request, dumps
from meshing.friction_mesh import FrictionMesh

LIM = Limits()


def _lying_cylinder(radius=0.03):
    m = trimesh.creation.cylinder(radius=radius, height=0.16, sections=256)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    m.apply_translation((0.0, 0.0, radius))
    return FrictionMesh.uniform(m, 0.6, 0.001)


def test_the_patch_model_gives_a_cylinder_less_torsion_on_the_same_grasps():
    mesh = _lying_cylinder()
    kw = dict(friction="estimated", n_samples=300, top_k=10, seed=1, object_mass=0.4,
              torsion_radius=0.0139, max_tilt=0.6)
    uni = plan(mesh, **kw)                    # a torsion_radius alone: the uniform lever
    pat = plan(mesh, torsion_model="patch", **kw)
    both = plan(mesh, torsion_model="uniform", **kw)
    assert len(uni.grasps) == len(pat.grasps) > 3   # ranked by quality: the same grasps
    for a, b, c in zip(uni.grasps, pat.grasps, both.grasps, strict=True):
        np.testing.assert_array_equal(a.contacts, b.contacts)
        assert a.hold == c.hold
        assert a.p_hold == c.p_hold
        assert b.hold <= a.hold * (1 + 1e-9)
    assert any(b.hold < 0.7 * a.hold for a, b in zip(uni.grasps, pat.grasps, strict=True))


def test_a_plan_request_takes_the_torsion_model_in_fgrasp_2():
    ok = decode_request("plan-request", dumps({"version": "fgrasp/2", "object_id": "x",
                                               "torsion_model": "patch"}), None, LIM)
    assert ok.doc["torsion_model"] == "patch"
    with pytest.raises(ServiceError) as exc:
        decode_request("plan-request", dumps({"version": "fgrasp/2", "object_id": "x",
                                              "torsion_model": "elliptic"}), None, LIM)
    assert (exc.value.code, exc.value.field) == (ErrorCode.SCHEMA, "torsion_model")
    with pytest.raises(ServiceError) as exc:
        decode_request("plan-request", dumps({"version": "fgrasp/1", "object_id": "x",
                                              "torsion_model": "patch"}), None, LIM)
    assert (exc.value.code, exc.value.field) == (ErrorCode.VERSION, "torsion_model")
