"""The offline diagnosis of the generalisation study (benchmarks/diagnose_generalise.py):
its error split and oracles on a case whose answers are known by construction."""


import numpy as np
import pytest

from benchmarks import diagnose_generalise as dg
from friction_model import EstimatedCloud, HapticTrace, PointCloud


def _case():
    # three materials on a line of 300 points: 0 (mu 0.3) touched by a stroke that
    # reads 0.35, 1 (mu 0.9) untouched of a distinct colour, 2 (mu 0.5) untouched of
    # nearly material 0's colour
    n = 300
    xyz = np.c_[np.linspace(0, 0.3, n), np.zeros(n), np.zeros(n)]
    part = np.repeat([0, 1, 2], 100)
    rgb = np.array([[0.8, 0.2, 0.2], [0.2, 0.2, 0.8], [0.82, 0.21, 0.18]])
    k = 20
    trace = HapticTrace(xyz[10:30], np.full(k, 0.35 * 5.0), np.full(k, 5.0),
                        np.arange(k) * 0.01)
    return {"name": "gen_x", "seed": 0, "obj": PointCloud(xyz, rgb[part]),
            "labels": np.arange(n) // 50, "traces": [trace], "part": part,
            "contact_part": [np.zeros(k, int)], "mu_true": np.array([0.3, 0.9, 0.5]),
            "part_rgb": rgb}


def test_error_split_and_oracles_on_a_known_case():
    case = _case()
    explored = case["labels"] == 0                       # the first 50 points
    mu = np.where(case["part"] == 0, 0.35, 0.35)          # the touched colour everywhere
    est = EstimatedCloud(case["obj"], mu, np.full(300, 0.01), case["labels"], explored)
    r = dg.diagnose(case, 1, est)
    kinds = {m["material"]: m["kind"] for m in r["materials"]}
    assert kinds == {0: "touched", 1: "untouched", 2: "similar"}
    m0 = r["materials"][0]
    assert m0["reading"] == pytest.approx(0.35)
    assert m0["reading_error"] == pytest.approx(0.05)
    # unexplored: 50 points of material 0 (error 0.05), 100 of 1 (0.55), 100 of 2 (0.15)
    assert r["mae_unexplored"] == pytest.approx((50 * 0.05 + 100 * 0.55 + 100 * 0.15) / 250)
    # oracles: material 0 gets its reading; the untouched ones the prior's median 0.65
    # (segmentation) or their truth (readings)
    seg = (50 * 0.05 + 100 * abs(0.65 - 0.9) + 100 * abs(0.65 - 0.5)) / 250
    assert r["oracle"]["segmentation"] == pytest.approx(seg)
    assert r["oracle"]["readings"] == pytest.approx(50 * 0.05 / 250)
    s = dg.summary([r])
    assert s["n_materials_by_kind"] == {"touched": 1, "similar": 1, "untouched": 1}
    assert sum(s["error_share_by_kind"].values()) == pytest.approx(1.0)
    assert s["error_share_by_kind"]["untouched"] == pytest.approx(0.55 * 0.4 / (
        0.05 * 0.2 + 0.55 * 0.4 + 0.15 * 0.4))


def test_a_touched_materials_error_splits_into_its_reading_and_the_rest():
    case = _case()
    explored = case["labels"] == 0
    # material 0's unexplored points: half at its reading 0.35 (error 0.05, all of it the
    # reading's), half at 0.45 (error 0.15: 0.05 the reading's, 0.10 the spread's)
    mu = np.full(300, 0.35)
    mu[75:100] = 0.45
    est = EstimatedCloud(case["obj"], mu, np.full(300, 0.01), case["labels"], explored)
    r = dg.diagnose(case, 1, est)
    m0, m1 = r["materials"][0], r["materials"][1]
    assert m0["mae_unexplored"] == pytest.approx(0.10)
    assert m0["mae_unexplored_from_reading"] == pytest.approx(0.05)
    assert m1["mae_unexplored_from_reading"] is None           # untouched: no reading
    s = dg.summary([r])
    total = 0.10 * 0.2 + 0.55 * 0.4 + 0.15 * 0.4
    split = s["error_share_touched_split"]
    assert split["reading"] == pytest.approx(0.05 * 0.2 / total)
    assert split["association_and_spread"] == pytest.approx(0.05 * 0.2 / total)
    assert split["reading"] + split["association_and_spread"] == pytest.approx(
        s["error_share_by_kind"]["touched"])


def test_a_touched_material_the_estimate_calls_unexplained_is_counted_apart():
    from friction_model.params import SPATIAL

    case = _case()
    explored = case["labels"] == 0
    # material 0 pressed, but given an unexplained colour's SD (its samples set aside)
    var = np.where(case["part"] == 0, SPATIAL.unexplained_sd ** 2, 0.01)
    est = EstimatedCloud(case["obj"], np.full(300, 0.35), var, case["labels"], explored)
    r = dg.diagnose(case, 1, est)
    assert [m["unexplained"] for m in r["materials"]] == [True, False, False]
    s = dg.summary([r])
    assert s["n_touched_unexplained"] == 1
    assert s["error_share_touched_unexplained"] == pytest.approx(
        s["error_share_by_kind"]["touched"])
    # at the SD of a material its samples explain, nothing is counted apart
    est = EstimatedCloud(case["obj"], np.full(300, 0.35), np.full(300, 0.01),
                         case["labels"], explored)
    s = dg.summary([dg.diagnose(case, 1, est)])
    assert s["n_touched_unexplained"] == 0
    assert s["error_share_touched_unexplained"] == 0.0


def test_the_reading_is_the_force_split_about_the_fingers_motion():
    # the finger slides along +x on a face tilted 20 deg from the press: the measured
    # force is mu = 0.3 along the motion, the rest square to it; the trace carries the
    # press split, which reads the tilt as tan(atan(0.3) + 20 deg)
    case = _case()
    k = 20
    tilt = np.radians(20.0)
    motion = np.array([np.cos(tilt), 0.0, np.sin(tilt)])
    normal = np.array([-np.sin(tilt), 0.0, np.cos(tilt)])
    x = case["obj"].xyz[10:30, 0]
    contact = np.c_[x, np.zeros(k), x * np.tan(tilt)]
    force = np.tile(5.0 * normal - 0.3 * 5.0 * motion, (k, 1))
    press_fn = np.abs(force[:, 2])                      # along the press, -z
    press_ft = np.linalg.norm(force[:, :2], axis=1)
    case["traces"] = [HapticTrace(contact, press_ft, press_fn, np.arange(k) * 0.01,
                                  force=force, press=np.tile([0.0, 0.0, -1.0], (k, 1)))]
    assert np.median(press_ft / press_fn) > 0.6         # what the press split reads
    explored = case["labels"] == 0
    est = EstimatedCloud(case["obj"], np.full(300, 0.3), np.full(300, 0.01), case["labels"],
                         explored)
    m0 = dg.diagnose(case, 1, est)["materials"][0]
    assert m0["reading"] == pytest.approx(0.3, abs=1e-6)
    assert m0["reading_error"] == pytest.approx(0.0, abs=1e-6)
