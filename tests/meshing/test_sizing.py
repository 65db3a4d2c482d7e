import numpy as np
import pytest

from fgrasp_core.checks import InputError
from meshing.sizing import (
    AUTO_DEPTH_RANGE,
    FACE_COUNT_RANGE,
    MAX_GRID_CELLS,
    cell_size,
    choose_depth,
    target_faces,
)


def test_a_mug_gets_depth_six_and_cells_under_half_the_pad():
    ext = np.array([0.08, 0.07, 0.11])
    d = choose_depth(ext, 0.005)
    assert d == 6
    assert cell_size(ext, d) <= 0.0025 < cell_size(ext, d - 1)
    # a finer finger needs a finer grid
    assert choose_depth(ext, 0.002) == 7           # 1.1 * 0.11 / 2**7 = 0.95 mm


def test_depth_stays_in_range_and_within_the_cell_budget():
    assert choose_depth(np.array([0.01, 0.01, 0.01])) == AUTO_DEPTH_RANGE[0]
    big = np.array([1.5, 1.5, 1.5])
    d = choose_depth(big, 0.0005)
    assert AUTO_DEPTH_RANGE[0] <= d <= AUTO_DEPTH_RANGE[1]
    assert d == AUTO_DEPTH_RANGE[0] or np.prod(np.ceil(big / cell_size(big, d)) + 1) \
        <= MAX_GRID_CELLS


def test_face_target_follows_area_and_stays_in_range():
    assert target_faces(0.04, 0.005) == 6400
    assert target_faces(1e-6) == FACE_COUNT_RANGE[0]
    assert target_faces(10.0) == FACE_COUNT_RANGE[1]
    assert target_faces(0.04, 0.01) == 1600


@pytest.mark.parametrize("bad", [0.0, -0.005, 0.5, float("nan"), "wide"])
def test_bad_feature_size_is_refused(bad):
    with pytest.raises(InputError, match=r"feature_size: expected a length"):
        target_faces(0.04, bad)
