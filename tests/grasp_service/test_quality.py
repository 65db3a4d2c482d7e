import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from grasp_service.quality import (
    contact_wrenches,
    ferrari_canny_l1,
    ferrari_canny_l1_batch,
    ferrari_canny_l1_reference,
    tangent_frames,
)

PINCH_P = np.array([[0.0, -0.02, 0.0], [0.0, 0.02, 0.0]])
PINCH_N = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
C = np.zeros(3)
RHO = 0.05


def test_box_pinch_grows_with_mu_and_is_zero_without_friction():
    qs = [ferrari_canny_l1(PINCH_P, PINCH_N, [mu, mu], C, RHO)
          for mu in (0.0, 0.1, 0.3, 0.6, 1.0)]
    assert qs[0] == 0.0
    assert all(b > a for a, b in zip(qs, qs[1:], strict=False))


def test_box_pinch_closed_form():
    # Symmetric pinch through the centre: the nearest facet is set by the
    # torsion wrench; the value scales linearly with mu (all terms do).
    q1 = ferrari_canny_l1(PINCH_P, PINCH_N, [0.2, 0.2], C, RHO)
    q2 = ferrari_canny_l1(PINCH_P, PINCH_N, [0.4, 0.4], C, RHO)
    assert q2 == pytest.approx(2 * q1, rel=1e-6)


def test_normals_that_do_not_oppose_give_zero():
    n = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    assert ferrari_canny_l1(PINCH_P, n, [0.5, 0.5], C, RHO) == 0.0


def test_hard_point_contacts_cannot_resist_torsion():
    # Two point contacts: wrench space is flat about the grasp axis (REFERENCES.md).
    assert ferrari_canny_l1(PINCH_P, PINCH_N, [0.8, 0.8], C, RHO, contact_radius=0.0) == 0.0


def test_dexnet_baseline_of_the_benchmark_matches_the_fast_path():
    """The benchmark's one-QP-per-facet baseline (it shares the wrench builder; the
    independent reference is test_quality_reference.py)."""
    rng = np.random.default_rng(7)
    for _ in range(4):
        p = PINCH_P + rng.normal(scale=0.003, size=(2, 3))
        mu = rng.uniform(0.2, 1.0, 2)
        fast = ferrari_canny_l1(p, PINCH_N, mu, C, RHO)
        slow = ferrari_canny_l1_reference(p, PINCH_N, mu, C, RHO)
        assert fast > 0
        assert fast == pytest.approx(slow, abs=1e-6)


def test_rigid_motion_leaves_quality_unchanged():
    rng = np.random.default_rng(2235)
    p = PINCH_P + rng.normal(scale=0.004, size=(2, 3))
    mu = np.array([0.4, 0.7])
    q = ferrari_canny_l1(p, PINCH_N, mu, C, RHO)
    for _ in range(5):
        R = Rotation.random(random_state=rng).as_matrix()
        t = rng.normal(size=3)
        q_moved = ferrari_canny_l1(p @ R.T + t, PINCH_N @ R.T, mu, R @ C + t, RHO)
        assert q_moved == pytest.approx(q, rel=1e-7)


def test_raising_one_contacts_mu_never_lowers_quality():
    rng = np.random.default_rng(11)
    for _ in range(20):
        p = PINCH_P + rng.normal(scale=0.004, size=(2, 3))
        mu = rng.uniform(0.05, 1.0, 2)
        base = ferrari_canny_l1(p, PINCH_N, mu, C, RHO)
        i = rng.integers(2)
        raised = mu.copy()
        raised[i] += rng.uniform(0.01, 0.5)
        assert ferrari_canny_l1(p, PINCH_N, raised, C, RHO) >= base - 1e-12


def test_batch_equals_single():
    rng = np.random.default_rng(3)
    b = 40  # above the threaded-batch threshold
    P = PINCH_P[None] + rng.normal(scale=0.004, size=(b, 2, 3))
    N = np.broadcast_to(PINCH_N, (b, 2, 3))
    M = rng.uniform(0.0, 1.0, (b, 2))
    batch = ferrari_canny_l1_batch(P, N, M, C, RHO)
    single = [ferrari_canny_l1(P[i], N[i], M[i], C, RHO) for i in range(b)]
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12)


def test_wrench_count_and_torque_scaling():
    w = contact_wrenches(PINCH_P[None], PINCH_N[None], np.array([[0.5, 0.5]]), C, RHO,
                         num_edges=6, contact_radius=0.005)
    assert w.shape == (1, 2 * (6 + 2), 6)
    # the soft-finger pair differs only in torsion about the normal: 2 gamma / rho
    soft = w[0, 6:8]
    np.testing.assert_allclose(soft[0, 3:] - soft[1, 3:],
                               2 * (2 / 3) * 0.5 * 0.005 * PINCH_N[0] / RHO)


def test_tangent_frames_are_orthonormal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(100, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t1, t2 = tangent_frames(n)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t1, n), 0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t2, n), 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(t1, t2), n, atol=1e-12)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"points": np.zeros((2, 2))}, r"points: expected \(n, 3\)"),
    ({"normals": np.zeros((3, 3))}, r"normals: expected \(2, 3\)"),
    ({"normals": PINCH_N * 2}, "unit vectors"),
    ({"mu": [-0.1, 0.5]}, ">= 0"),
    ({"mu": [np.nan, 0.5]}, "NaN"),
    ({"rho": 0.0}, "rho must be a positive"),
    ({"num_edges": 2}, "num_edges"),
    ({"contact_radius": -1.0}, "contact_radius"),
])
def test_bad_input_is_named(kwargs, match):
    args = {"points": PINCH_P, "normals": PINCH_N, "mu": [0.5, 0.5], "center": C, "rho": RHO}
    extra = {k: kwargs.pop(k) for k in ("num_edges", "contact_radius") if k in kwargs}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        ferrari_canny_l1(args["points"], args["normals"], args["mu"], args["center"],
                         args["rho"], **extra)
