"""The generalisation study: scoring against generated truth, failures counted, targets,
the report, the command line."""

import json
import math
import os

import numpy as np
import pytest

from fgrasp_app.experiment.generalise import (
    generalise_targets,
    load_pressed_parts,
    load_run,
    run_generalise,
    score_run,
    summarise,
    touched_parts,
)
from fgrasp_core.checks import InputError
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from robot_bridge.objects import load_object, sample_surface
from robot_bridge.objects.generator import generate_object


def _row(seed, mae, within=0.95, *, ok=True, ratios=(), kind="primitive"):
    if not ok:
        return {"seed": seed, "name": f"gen_{seed:05d}", "kind": kind, "ok": False,
                "stage": "explore", "error": "InputError: no stroke", "seconds": 1.0}
    return {"seed": seed, "name": f"gen_{seed:05d}", "kind": kind, "shape": "box", "ok": True,
            "mu": [0.2, 0.8], "strokes": [{"mae_unexplored": mae + 0.1, "side": False},
                                          {"mae_unexplored": mae, "side": True}],
            "mae_unexplored": mae, "within_2sd": within, "n_points": 100,
            "untouched": [{"material": 1, "sd_ratio": r, "sd_median": 0.3} for r in ratios],
            "failed_strokes": [], "seconds": 2.0}


def test_failures_count_as_infinite_error_and_zero_coverage():
    rows = [_row(i, 0.01 * (i + 1)) for i in range(8)] + [_row(8, 0, ok=False),
                                                          _row(9, 0, ok=False)]
    s = summarise(rows, 2)
    assert s["n_failed"] == 2
    assert len(s["failures"]) == 2
    # the median of 10 with 2 infinite: the 5th/6th values, 0.05/0.06 -> "higher" 0.06
    assert s["mae_unexplored_after_2"]["median"] == pytest.approx(0.06)
    assert s["mae_unexplored_after_2"]["p90"] is None            # a failure: infinite
    assert s["mae_unexplored_after_1"]["median"] == pytest.approx(0.16)
    assert s["within_2sd_mean"] == pytest.approx(0.95 * 8 / 10)
    study = {"summary": s, "budget": 2, "seeds": [0, 10], "held_out": True}
    met = {t[0].split(" ")[0]: t[1] for t in generalise_targets(study)}
    assert met["median"] is False
    assert met["90th"] is False
    assert met["within-2-SD"] is False


def test_targets_met_and_the_never_touched_ratio():
    rows = [_row(i, 0.02, 0.97, ratios=(4.0,) if i % 2 else ()) for i in range(10)]
    study = {"summary": summarise(rows, 2), "budget": 2, "seeds": [1000, 1010],
             "held_out": True}
    t = generalise_targets(study)
    assert all(met for _, met, _ in t), t
    rows[1]["untouched"][0]["sd_ratio"] = 2.0
    t = generalise_targets({**study, "summary": summarise(rows, 2)})
    assert not t[3][1]
    assert "4 of 5" in t[3][2]
    t = generalise_targets({**study, "held_out": False})
    assert "NOT held out" in t[0][2]


def test_score_run_against_the_generated_truth(tmp_path):
    g = generate_object(5, tmp_path, kind="primitive")
    spec = load_object(g.file)
    T = spec.world_from_object()
    xyz, _, part = sample_surface(spec, 3000, seed=1, world_from_object=T)
    truth = spec.mu[part]
    mu = truth.copy()
    mu[part > 0] += 0.2                             # the untouched materials off by 0.2 ...
    sd = np.where(part > 0, 0.3, 0.02)              # ... and honestly uncertain
    explored = part == 0
    est = EstimatedCloud(PointCloud(xyz, np.full((len(xyz), 3), 0.5)), mu, sd ** 2,
                         np.zeros(len(xyz), int), explored)
    on0 = xyz[part == 0][:20]
    trace = HapticTrace(on0, np.ones(20), np.full(20, 5.0), np.arange(20) * 0.01)
    s = score_run(spec, T, est, trace)
    assert s["mae_unexplored"] == pytest.approx(0.2, abs=1e-9)
    assert s["within_2sd"] == pytest.approx(1.0)
    assert [m["touched"] for m in s["materials"]] == [True] + [False] * (len(spec.parts) - 1)
    assert [u["material"] for u in s["untouched"]] == list(range(1, len(spec.parts)))
    assert all(u["sd_ratio"] == pytest.approx(0.3 / 0.02) for u in s["untouched"])


def test_the_simulators_pressed_parts_decide_what_was_touched(tmp_path):
    g = generate_object(5, tmp_path, kind="primitive")
    spec = load_object(g.file)
    T = spec.world_from_object()
    xyz, _, part = sample_surface(spec, 3000, seed=1, world_from_object=T)
    est = EstimatedCloud(PointCloud(xyz, np.full((len(xyz), 3), 0.5)), spec.mu[part],
                         np.full(len(xyz), 0.01), np.zeros(len(xyz), int), part == 0)
    on0 = xyz[part == 0][:20]
    trace = HapticTrace(on0, np.ones(20), np.full(20, 5.0), np.arange(20) * 0.01)
    # the recorded contacts lie on material 0, but the hand pressed material 1 at every
    # sample but the first (and nothing at the first): the pressed parts decide
    pressed = np.r_[-1, np.ones(19, int)]
    np.testing.assert_array_equal(touched_parts(spec, T, trace, pressed), pressed)
    np.testing.assert_array_equal(touched_parts(spec, T, trace), np.zeros(20))
    s = score_run(spec, T, est, trace, pressed=pressed)
    assert [m["touched"] for m in s["materials"]][:2] == [False, True]
    assert 0 in [u["material"] for u in s["untouched"]]
    for bad in (np.ones(19, int), np.ones(20), np.full(20, len(spec.parts)),
                np.full(20, -2)):
        with pytest.raises(InputError, match="pressed: expected") as info:
            touched_parts(spec, T, trace, bad)
        assert info.value.field == "pressed"


def test_report_table_and_figures_from_a_study(tmp_path):
    from fgrasp_app.experiment.generalise_commands import _table, format_generalise_summary
    from fgrasp_app.experiment.generalise_figures import write_generalise_section
    from fgrasp_app.experiment.report import write_report

    rows = [_row(i, 0.03, ratios=(5.0,)) for i in range(3)] + [_row(3, 0, ok=False)]
    study = {"summary": summarise(rows, 2), "budget": 2, "seeds": [1000, 1004],
             "held_out": True, "rows": rows, "seconds_total": 9.0}
    items = write_generalise_section(study, tmp_path)
    assert {os.path.basename(p) for p, _ in items} >= {"generalise_objects.png",
                                                      "generalise_untouched.png"}
    metrics = {"generalise": study, "targets": []}
    path = write_report(str(tmp_path), metrics, images={"s": items}, targets=[],
                        tables={"the objects": _table(study)})
    page = open(path).read()
    assert "FAILED at explore" in page
    assert "the objects" in page
    assert page.count("<img") == 2
    text = format_generalise_summary({**metrics, "report": path})
    assert "gen_00003" in text
    assert "0.130 / 0.030" in text


def test_bad_arguments_are_refused(tmp_path):
    from fgrasp_core.checks import InputError

    with pytest.raises(InputError, match="n must be an integer in"):
        run_generalise(str(tmp_path), n=0)
    with pytest.raises(InputError, match="seed must be an integer >= 0"):
        run_generalise(str(tmp_path), n=1, first_seed=-3)


def test_command_line_errors_name_the_option(capsys, tmp_path):
    from fgrasp_app.cli import main

    assert main(["experiment", "generalise", "-o", str(tmp_path), "--n", "0"]) == 2
    err = capsys.readouterr().err
    assert "--n must be in [1, 1000]" in err
    assert "Traceback" not in err
    assert main(["experiment", "generalise", "-o", str(tmp_path), "--budget", "9"]) == 2
    assert "--budget must be in [1, 8]" in capsys.readouterr().err


@pytest.mark.slow
def test_one_generated_object_end_to_end(tmp_path, capsys):
    from fgrasp_app.cli import main

    assert main(["experiment", "generalise", "-o", str(tmp_path), "--n", "1", "--seed",
                 "13", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    row = metrics["generalise"]["rows"][0]
    assert metrics["generalise"]["held_out"] is False          # 13 is a tuning seed
    assert row["ok"], row.get("error")
    assert row["n_strokes"] == 2
    assert math.isfinite(row["mae_unexplored"])
    assert os.path.exists(tmp_path / "report.html")
    assert os.path.exists(tmp_path / "runs" / row["name"] / "stroke_1.json")
    # the simulator's pressed part of every sample is kept beside the traces, and every
    # material the study calls touched was pressed at some sample
    folder = str(tmp_path / "runs" / row["name"])
    pressed = load_pressed_parts(folder)
    _, _, traces = load_run(folder)
    assert [len(p) for p in pressed] == [len(t) for t in traces]
    seen = set(np.concatenate(pressed).tolist())
    assert (seen - {-1}) <= set(range(len(row["materials"])))
    assert seen != {-1}
    assert {k for k, m in enumerate(row["materials"]) if m["touched"]} == seen - {-1}
