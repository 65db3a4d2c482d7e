import json

import numpy as np
import pytest

from fgrasp_app.experiment.grasp_stats import (
    reliability_bins,
    roc_auc,
    roc_curve,
    stratified_sample,
    success_cell,
    wilson,
)
from fgrasp_app.experiment.grasp_study import (
    SANITY,
    StudyConfig,
    read_journal,
    study_targets,
    summarise,
)
from fgrasp_core.checks import InputError


def test_wilson_interval_known_values():
    lo, hi = wilson(0, 10)
    assert lo == 0.0
    assert hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson(0, 0) == [0.0, 1.0]
    assert success_cell([True, False, True])["success"] == 2


def test_roc_auc_ranks_and_ties():
    assert roc_auc([0.1, 0.2, 0.8, 0.9], [False, False, True, True]) == 1.0
    assert roc_auc([0.9, 0.8, 0.2, 0.1], [False, False, True, True]) == 0.0
    assert roc_auc([0.5, 0.5, 0.5, 0.5], [False, True, False, True]) == 0.5
    assert roc_auc([0.3, 0.4], [True, True]) is None
    fpr, tpr = roc_curve([0.1, 0.2, 0.8, 0.9], [False, False, True, True])
    assert fpr[0] == 0
    assert tpr[-1] == 1
    assert np.all(np.diff(fpr) >= 0)
    # the area under the curve's steps is the Mann-Whitney AUC
    rng = np.random.default_rng(2)
    s = rng.normal(size=200)
    y = s + rng.normal(size=200) > 0
    fpr, tpr = roc_curve(s, y)
    assert np.trapezoid(tpr, fpr) == pytest.approx(roc_auc(s, y), abs=1e-12)


def test_reliability_bins_count_every_trial():
    p = np.array([0.0, 0.05, 0.3, 0.5, 0.9, 1.0, 1.0])
    y = np.array([0, 0, 1, 0, 1, 1, 1], dtype=bool)
    bins = reliability_bins(p, y)
    assert sum(b["n"] for b in bins) == len(p)
    assert bins[-1]["n"] == 3
    assert bins[-1]["observed"] == 1.0
    assert bins[0]["observed"] == 0.0


def test_stratified_sample_spreads_over_the_range():
    rng = np.random.default_rng(0)
    values = rng.exponential(size=100)  # skewed, like Ferrari-Canny qualities
    pick = stratified_sample(values, 10, 5, rng)
    assert len(pick) == len(set(pick)) == 10
    rank = np.argsort(np.argsort(values))[pick]   # 0 = lowest quality
    assert np.bincount(rank // 20, minlength=5).tolist() == [2, 2, 2, 2, 2]
    assert stratified_sample(values[:4], 10, 5, rng).tolist() == [0, 1, 2, 3]


def _run(obj, seed, cal, sets, n_valid=10, none_hold=False):
    row = lambda ok, q, h, p: {"quality": q, "hold": h, "p_hold": p, "success": ok,  # noqa: E731
                               "stage": "none" if ok else "lift", "reason": "", "mu": [0.5, 0.5],
                               "displacement": 0.0, "hold_soft": h, "p_hold_soft": p}
    labels = [*StudyConfig().rankings(), SANITY]
    return {"object": obj, "seed": seed, "mass_kg": 0.3, "materials_estimated": [],
            "object_mass": {}, "n_valid": n_valid, "rejections": {},
            "plans": {"p_hold": {"hold_summary": {"predicted_to_hold": 0 if none_hold else 3}}},
            "calibration": [row(*c) for c in cal],
            "sets": {lab: [row(*c) for c in sets.get(lab, [])] for lab in labels},
            "distinct_trials": len(cal), "seconds": {"total": 1.0}}


def test_summary_auc_success_and_targets():
    good, bad = (True, 0.01, 2.0, 0.9), (False, 0.02, 0.3, 0.1)
    runs = [_run("mug", 0, [good, bad, good, bad], {"p_hold": [good] * 5,
                                                     "estimated": [bad, good, bad, bad, bad]}),
            _run("hammer", 0, [bad, bad], {"p_hold": [bad] * 5, "estimated": [bad] * 5},
                 none_hold=True)]
    m = summarise(runs, [{"object": "x", "seed": 0, "error": "InputError", "message": "m"}],
                  StudyConfig())
    assert m["trials"] == 6
    assert m["auc"]["p_hold"] == 1.0
    assert m["auc"]["ferrari_canny"] == 0.0
    assert m["success"]["p_hold"]["success"] == 5
    assert m["success"]["p_hold"]["trials"] == 10
    assert m["per_object"]["mug"]["success"]["estimated"]["success"] == 1
    assert m["failed_runs"][0]["object"] == "x"
    m["seconds_total"] = 100.0
    targets = {t: ok for t, ok, _ in study_targets(m, quick=True)}
    assert targets["AUC of p_hold above Ferrari-Canny's in the same run"]
    assert targets["... and strictly more often summed over the library"]
    hammer = next(ok for t, ok in targets.items() if t.startswith("hammer"))
    assert hammer  # 0/5, but the reply said none is predicted to hold
    assert not targets["at least 40 calibration trials"]


def test_report_writes_metrics_figures_and_tables(tmp_path):
    from fgrasp_app.experiment.grasp_commands import format_grasp_summary, write_grasp_report

    good, bad = (True, 0.01, 2.0, 0.9), (False, 0.02, 0.3, 0.1)
    m = summarise([_run("mug", 0, [good, bad] * 3, {"p_hold": [good] * 5})], [], StudyConfig())
    m.update(seconds_total=12.0, finger_check=None)
    path = write_grasp_report(m, str(tmp_path), quick=True, objects=["mug"])
    html = open(path).read()
    assert "Success per object and ranking" in html
    assert "Reliability of p_hold" in html
    assert (tmp_path / "reliability.png").read_bytes()[:4] == b"\x89PNG"
    back = json.loads((tmp_path / "metrics.json").read_text())
    assert back["trials"] == 6
    assert back["targets"]
    assert "AUC over 6 calibration trials" in format_grasp_summary(m)


@pytest.mark.parametrize(("argv", "message"), [
    (["--seeds", "0"], "--seeds must be in"), (["--calibration", "-1"], "--calibration must be"),
    (["--objects", "teapot"], "unknown object 'teapot'")])
def test_grasps_command_refuses_bad_options(tmp_path, capsys, argv, message):
    from fgrasp_app.cli import main

    assert main(["experiment", "grasps", "-o", str(tmp_path / "out"), *argv]) == 2
    assert message in capsys.readouterr().err


def test_grasps_command_keeps_a_folder_it_was_not_told_to_overwrite(tmp_path, capsys):
    from fgrasp_app.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    assert main(["experiment", "grasps", "-o", str(out), "--quick"]) == 2
    assert "directory exists and is not empty; pass --force" in capsys.readouterr().err
    assert (out / "metrics.json").read_text() == "{}"
    # a refused option leaves no new folder behind
    assert main(["experiment", "grasps", "-o", str(tmp_path / "new"), "--seeds", "0"]) == 2
    assert not (tmp_path / "new").exists()


def test_the_p_hold_ranking_auc_breaks_p_hold_ties_by_hold():
    from fgrasp_app.experiment.grasp_study import _auc_block

    rows = [dict(success=s, hold=h, p_hold=p, quality=0.1)
            for s, h, p in [(True, 2.0, 1.0), (False, 1.5, 1.0), (True, 1.5, 1.0),
                            (False, 0.5, 0.0), (True, 0.9, 0.3)]]
    auc = _auc_block(rows)
    # pairs (held, dropped): 1, 1 | 0.5 (equal p and hold), 1 | 0, 1  -> 4.5 / 6
    assert auc["p_hold_ranking"] == pytest.approx(4.5 / 6)
    assert auc["p_hold"] == pytest.approx(4.0 / 6)   # p ties at 1.0 count half
    assert auc["p_hold_decided"] == pytest.approx(0.8)


def _journal(tmp_path, lines) -> str:
    (tmp_path / "runs.jsonl").write_text("".join(json.dumps(d) + "\n" for d in lines))
    return str(tmp_path)


def test_read_journal_returns_the_finger_and_the_runs_with_trials(tmp_path):
    finger = {"torsion_radius": 0.0139, "patch_radius": 0.0139, "torsion_model": "patch"}
    run = {"object": "brush", "calibration": [{"success": True}], "mesh_ply_b64": "cGx5"}
    empty = {"object": "rasp", "calibration": [], "mesh_ply_b64": ""}
    folder = _journal(tmp_path, [{"kind": "finger_check", "doc": {"fitted_finger": finger}},
                                 {"kind": "run", "doc": run}, {"kind": "run", "doc": empty}])
    got_finger, runs = read_journal(folder)
    assert got_finger == finger
    assert [r["object"] for r in runs] == ["brush"]


def test_read_journal_names_a_missing_or_partial_journal(tmp_path):
    with pytest.raises(InputError, match="runs.jsonl: no such file"):
        read_journal(tmp_path / "nothing")
    run = {"object": "brush", "calibration": [{"success": True}], "mesh_ply_b64": "cGx5"}
    folder = _journal(tmp_path, [{"kind": "run", "doc": run}])   # no finger check
    with pytest.raises(InputError, match="needs a full study's journal"):
        read_journal(folder)
