import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fgrasp_core.checks import InputError
from grasp_service.grasp import FrictionMode, Grasp, grasps_from_dicts, pose_from_msg, pose_to_msg


def _grasp(rng) -> Grasp:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return Grasp(T, 0.03, rng.normal(size=(2, 3)), np.array([[0, 1.0, 0], [0, -1.0, 0]]),
                 np.array([0.4, 0.9]), np.array([0.01, 0.02]), 0.012, "estimated")


def test_pose_round_trip_and_xyzw_order():
    rng = np.random.default_rng(2235)
    for _ in range(10):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T[:3, 3] = rng.normal(size=3)
        np.testing.assert_allclose(pose_from_msg(pose_to_msg(T)), T, atol=1e-12)
    # 90 degrees about z: q_xyzw = (0, 0, sin 45, cos 45)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    np.testing.assert_allclose(pose_to_msg(T)["orientation"], [0, 0, 2**-0.5, 2**-0.5])


def test_grasp_json_round_trip():
    rng = np.random.default_rng(1)
    g = _grasp(rng)
    d = g.to_dict()
    assert set(d) == {"pose", "width", "contacts", "normals", "contact_mu", "contact_mu_var",
                      "quality", "friction_mode"}
    h = grasps_from_dicts({"grasps": [d]})[0]
    np.testing.assert_allclose(h.pose, g.pose, atol=1e-12)
    np.testing.assert_allclose(h.contacts, g.contacts)
    assert h.quality == g.quality
    assert h.friction_mode == "estimated"


@pytest.mark.parametrize(("text", "kind", "value"), [
    ("uniform:0.5", "uniform", 0.5), ("estimated", "estimated", 0.0), ("lcb:2", "lcb", 2.0),
    (" LCB:1.5 ", "lcb", 1.5),
])
def test_friction_mode_parse(text, kind, value):
    m = FrictionMode.parse(text)
    assert (m.kind, m.value) == (kind, value)
    assert FrictionMode.parse(str(m)) == m


def test_friction_mode_contact_mu():
    mu, var = np.array([0.8, 0.3]), np.array([0.01, 0.04])
    np.testing.assert_allclose(FrictionMode.parse("uniform:0.4").contact_mu(mu, var), [0.4, 0.4])
    np.testing.assert_allclose(FrictionMode.parse("estimated").contact_mu(mu, var), mu)
    np.testing.assert_allclose(FrictionMode.parse("lcb:2").contact_mu(mu, var), [0.6, 0.0])


@pytest.mark.parametrize(("text", "match"), [
    ("uniform", "expected 'uniform:<mu>'"), ("uniform:-0.2", ">= 0"), ("lcb:1e999", "finite"),
    ("uniform:50", "not a physical"), ("magic:1", "expected"),
])
def test_friction_mode_errors(text, match):
    with pytest.raises(InputError, match=match):
        FrictionMode.parse(text)


@pytest.mark.parametrize(("mutate", "match"), [
    (lambda d: d.pop("pose"), "missing 'pose'"),
    (lambda d: d.__setitem__("width", -1), "width: must be finite and >= 0"),
    (lambda d: d["pose"].__setitem__("orientation", [0, 0, 0, 2]), "unit norm"),
    (lambda d: d.__setitem__("contacts", [[0, 0, 0]]), r"contacts: expected \(2, 3\)"),
    (lambda d: d["pose"].__setitem__("position", [0, 0]), r"position: expected \(3,\)"),
])
def test_grasp_from_dict_errors(mutate, match):
    d = _grasp(np.random.default_rng(0)).to_dict()
    mutate(d)
    with pytest.raises(InputError, match=match):
        Grasp.from_dict(d)


def test_grasps_from_dicts_rejects_non_lists():
    with pytest.raises(InputError, match="expected a list"):
        grasps_from_dicts({"grasps": 3})
