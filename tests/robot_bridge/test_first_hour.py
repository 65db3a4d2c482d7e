"""What a new user meets around the long commands: progress on stderr, a failed demo
that leaves no folder, the trial table with slip, and the partial report of
``fgrasp experiment active``."""

import json

import numpy as np

import robot_bridge.commands as commands
from fgrasp_app.cli import main
from grasp_service.planner import plan
from meshing.examples import two_material_mug
from robot_bridge.backend import FailureStage, TrialResult
from robot_bridge.progress import StageProgress


def test_progress_draws_nothing_when_stderr_is_not_a_terminal(capsys):
    with StageProgress(3, "study", "run") as bar:     # pytest's stderr is not a terminal
        assert not bar.enabled
        bar.callback("hammer seed 0", 3)("estimate", 1)
        bar.advance()
        bar.write("hammer seed 0: 12.0 s")
    assert capsys.readouterr().err == "hammer seed 0: 12.0 s\n"
    with StageProgress(3, "study", "run", lines=False) as bar:
        bar.write("not shown")
    assert capsys.readouterr().err == ""


def test_progress_shows_the_stage_on_a_terminal(capsys):
    bar = StageProgress(4, "explore --active", "stroke", enabled=True)
    bar.callback(budget=4, counts_strokes=True)("estimate", 2)
    assert bar.bar.n == 2
    assert bar.bar.postfix == "stroke 3/4, estimate"
    bar.callback("cork_trivet seed 1 active", 4)("capture", 0)
    assert bar.bar.postfix == "cork_trivet seed 1 active: capture"
    bar.close()
    assert "explore --active" in capsys.readouterr().err


def test_demo_that_fails_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "demo-out"
    assert main(["demo", "--samples", "0", "-o", str(out)]) == 2
    assert "--samples must be an integer in [1, 200000], got 0" in capsys.readouterr().err
    assert not out.exists()
    assert main(["demo", "--top", "0", "-o", str(out)]) == 2
    assert "--top must be an integer" in capsys.readouterr().err   # the flag, not top_k
    assert not out.exists()


class _Recorded:
    """A backend whose trials hold or fail as told (no simulator)."""

    def __init__(self, outcomes):
        self.outcomes = list(outcomes)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def execute(self, grasp, *, grasp_force=20.0):
        ok, stage, slip = self.outcomes.pop(0)
        return TrialResult(grasp, ok, stage, slip, "" if ok else "it slid out", 1.5)


def test_trial_prints_each_grasp_with_its_slip(tmp_path, monkeypatch, capsys):
    result = plan(two_material_mug(), friction="estimated", n_samples=300, top_k=2, seed=0)
    path = tmp_path / "grasps.json"
    path.write_text(json.dumps(result.to_dict()))
    outcomes = [(True, FailureStage.NONE, 0.0021), (False, FailureStage.ROTATE, 0.0315)]
    monkeypatch.setattr(commands, "_backend", lambda args, spec: _Recorded(outcomes))
    assert main(["trial", "--object", "yellow_mug", "--grasps", str(path)]) == 0
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    assert lines[0].split() == ["grasp", "quality", "slip", "(mm)", "result"]
    first, second = lines[1].split(), lines[2].split()
    assert first[:4] == ["1", f"{result.grasps[0].quality:.4f}", "2.1", "held"]
    assert second[:5] == ["2", f"{result.grasps[1].quality:.4f}", "31.5", "failed", "at"]
    assert "rotate - it slid out" in lines[2]
    assert lines[-1] == "1 of 2 grasps held"
    assert "grasp 2/2: failed at rotate - it slid out (1.5 s, slip 31.5 mm)" in err


def _fake_study(monkeypatch, seen):
    """Make the active study synthetic: each object takes no simulator, and the report
    on disk is looked at when the second object starts."""
    from fgrasp_app.experiment import active_study as st

    def run_object(name, seeds, budget, bar, references=None):
        if name == "hammer":
            seen.append(json.loads((seen[0] / "metrics.json").read_text()))
        rows = []
        for seed in range(seeds):
            row = {"seed": seed, "seconds": 1.0}
            for key, err in (("one_stroke", 0.05), ("one_stroke_colour_only", 0.1)):
                row[key] = {"mae_unexplored": err, "mae": err, "error": err, "within_2sd": 0.9}
            for method, errs in (("active", [0.08, 0.05]), ("random", [0.1, 0.09])):
                row[method] = {"per_stroke": [{"mae_unexplored": e, "mae": e, "error": e,
                                               "within_2sd": 0.9} for e in errs],
                               "area_weighted_sd": [0.1, 0.08], "stop_reason": "budget",
                               "failed_strokes": 0}
            rows.append(row)
            bar.advance()
        return name, {"seeds": rows}

    monkeypatch.setattr(st, "_run_object", run_object)


def test_experiment_active_writes_a_partial_report_after_each_object(tmp_path, monkeypatch,
                                                                     capsys):
    out = tmp_path / "out-active"
    seen = [out]
    _fake_study(monkeypatch, seen)
    assert main(["experiment", "active", "-o", str(out), "--objects", "cork_trivet", "hammer",
                 "--seeds", "2", "--budget", "2", "--no-grasps"]) == 0
    partial = seen[1]                      # what was on disk when the hammer started
    assert partial["partial"] is True
    assert list(partial["active_study"]["objects"]) == ["cork_trivet"]
    assert partial["description"].startswith("PARTIAL")
    final = json.loads((out / "metrics.json").read_text())
    assert final["partial"] is False
    assert list(final["active_study"]["objects"]) == ["cork_trivet", "hammer"]
    assert "(partial)" not in (out / "report.html").read_text()
    text = capsys.readouterr().out
    assert text.strip().splitlines()[-1].startswith("took ")
    assert np.isfinite(final["seconds_total"])
    # --json: the final metrics on stdout, as metrics.json has them
    assert main(["experiment", "active", "-o", str(out), "--force", "--objects", "cork_trivet",
                 "--seeds", "1", "--budget", "2", "--no-grasps", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    on_disk = json.loads((out / "metrics.json").read_text())
    assert printed["active_study"]["budget"] == 2
    assert {k: v for k, v in printed.items() if k != "report"} == on_disk
