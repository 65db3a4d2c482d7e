import json
import re
from pathlib import Path

import numpy as np
import pytest

from fgrasp_app.cli import build_parser
from fgrasp_app.experiment import active_study as st
from fgrasp_app.experiment.report import write_report
from fgrasp_app.experiment.study_stats import (
    NEVER_REASON,
    curve_stats,
    finite_stats,
    jsonable,
    run_values,
    strokes_to,
    strokes_to_floor_runs,
)
from fgrasp_core.checks import InputError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


DATA = Path(__file__).resolve().parent / "data"


def _score(err, w2):
    return {"mae_unexplored": err + 0.01, "mae": err, "error": err, "within_2sd": w2}


def _rows(active, random, floor):
    """Rows of a synthetic study: one per seed; ``active[i]`` the per-stroke errors
    of seed ``i`` (None: the run failed); ``floor`` one value or one per seed."""
    rows = []
    floors = floor if isinstance(floor, list) else [floor] * len(active)
    for i, (a, r) in enumerate(zip(active, random, strict=True)):
        row = {"seed": i, "one_stroke": _score(floors[i], 0.9),
               "one_stroke_colour_only": _score(floors[i] + 0.05, 0.9), "seconds": 1.0}
        for name, v in (("active", a), ("random", r)):
            row[name] = ({"error": "InputError: no stroke could be run"} if v is None else
                         {"per_stroke": [_score(e, 1.0 - e) for e in v],
                          "area_weighted_sd": [0.1] * len(v),
                          "stop_reason": "budget" if len(v) == 3 else "no_stroke",
                          "failed_strokes": 0})
        rows.append(row)
    return rows


def _study():
    budget = 3
    objs = {
        "cork_trivet": _rows([[0.12, 0.04, 0.03], [0.10, 0.06, 0.05]],
                             [[0.13, 0.11, 0.09], [0.12, 0.10, 0.08]], [0.08, 0.06]),
        "hammer": _rows([[0.30, 0.02], None], [[0.2, 0.2, 0.15], [0.2, 0.1, 0.1]], 0.01),
    }
    study = {"backend": "pybullet", "seeds": 2, "budget": budget, "tolerance": 0.01,
             "objects": {n: {"seeds": r, "summary": st._summary(r, budget, 0.01)}
                         for n, r in objs.items()},
             "grasps": {"hammer": {
                 "one_stroke": {"success": 1, "trials": 10, "executed": 8, "not_planned": 2,
                                "failed_runs": []},
                 "explore_to_grasp": {"success": 4, "trials": 10, "executed": 5,
                                      "not_planned": 0,
                                      "failed_runs": [{"seed": 1, "reason": "InputError: x"}]},
                 "strokes": [2, None]}},
             "seconds_total": 3.0}
    st._strokes_summary(study)
    return study


def test_values_stay_missing_after_an_early_stop_and_for_a_failed_run():
    rows = _rows([[0.30, 0.02], None], [[0.2, 0.2, 0.15], [0.2, 0.1, 0.1]], 0.01)
    v = run_values(rows, "active", 3, "error")
    np.testing.assert_array_equal(v[0], [0.30, 0.02, np.nan])     # not carried forward
    assert np.isnan(v[1]).all()                                     # the failed run
    c = curve_stats(v)
    assert c["mean"][:2] == pytest.approx([0.30, 0.02])
    assert c["mean"][2] is None
    assert c["n"] == [1, 1, 0]
    r = curve_stats(run_values(rows, "random", 3, "error"))
    assert r["mean"] == pytest.approx([0.2, 0.15, 0.125])
    assert r["median"] == pytest.approx([0.2, 0.15, 0.125])
    assert (r["min"], r["max"]) == ([0.2, 0.1, 0.1], [0.2, 0.2, 0.15])
    assert r["n"] == [2, 2, 2]


def test_finite_stats_and_jsonable():
    assert finite_stats([None, np.nan]) == {"mean": None, "median": None, "min": None,
                                            "max": None, "sd": None, "n": 0}
    s = finite_stats([1.0, None, 3.0, 8.0])
    assert (s["mean"], s["median"], s["min"], s["max"], s["n"]) == (4.0, 3.0, 1.0, 8.0, 3)
    assert s["sd"] == pytest.approx(np.std([1.0, 3.0, 8.0], ddof=1))
    assert jsonable([1.0, np.nan, np.inf]) == [1.0, None, None]


def test_strokes_to_floor_per_run_counts_failures_as_never():
    assert strokes_to([0.3, 0.05, 0.01], 0.05) == (2, False)
    assert strokes_to([0.3, None, 0.2], 0.05) == (4, True)
    rows = _rows([[0.30, 0.02], None, [0.5, 0.5, 0.5]],
                 [[0.2, 0.2, 0.15], [0.2, 0.1, 0.1], [0.01, 0.2, 0.2]], [0.01, 0.01, 0.05])
    runs = strokes_to_floor_runs(rows, "active", 3, 0.01)
    assert [r["strokes"] for r in runs] == [2, 4, 4]
    assert [r["reached"] for r in runs] == [True, False, False]
    assert runs[1]["reason"] == "InputError: no stroke could be run"
    assert runs[2]["reason"] == NEVER_REASON
    stopped = _rows([[0.30, 0.2]], [[0.2, 0.2, 0.15]], 0.01)
    assert strokes_to_floor_runs(stopped, "active", 3, 0.01)[0]["reason"] == \
        "stopped after 2 stroke(s): no_stroke"
    # each run against its own seed's floor: seed 2's 0.01 is within 0.05 + 0.01
    assert [r["strokes"] for r in strokes_to_floor_runs(rows, "random", 3, 0.01)] == [4, 4, 1]
    # a seed whose reference stroke failed has no floor: nothing to reach, not a run
    rows[0]["one_stroke"] = None
    assert len(strokes_to_floor_runs(rows, "active", 3, 0.01)) == 2


def test_the_old_benchmarks_counts_1_27_vs_2_33():
    """Counted per run from benchmarks/results/active.json of 034dd0e (the
    failed black-cup run as never), 1.27 vs 2.33 strokes, ratio 0.54, not 0.38."""
    old = json.loads((DATA / "active_study_034dd0e.json").read_text())
    runs = {m: [r for o in old["objects"].values()
                for r in strokes_to_floor_runs(o["seeds"], m, old["budget"], old["tolerance"])]
            for m in ("active", "random")}
    assert len(runs["active"]) == len(runs["random"]) == 75
    a = np.mean([r["strokes"] for r in runs["active"]])
    r = np.mean([r["strokes"] for r in runs["random"]])
    assert (round(a, 2), round(r, 2), round(a / r, 2)) == (1.27, 2.33, 0.54)
    failed = [x for x in runs["active"] if not x["reached"] and "no stroke" in x["reason"]]
    assert len(failed) == 1
    assert failed[0]["strokes"] == 5


def test_summary_and_targets():
    study = _study()
    s = study["objects"]["cork_trivet"]["summary"]
    assert s["active_error"] == pytest.approx([0.11, 0.05, 0.04])
    assert s["floor_error"] == pytest.approx(0.07)
    # per run: seed 0 0.04 <= 0.08 + 0.01 at 2; seed 1 0.06 <= 0.06 + 0.01 at 2
    assert [r["strokes"] for r in s["active_strokes_to_floor_runs"]] == [2, 2]
    # random: seed 0 0.09 <= 0.09 at 3; seed 1 never (0.08 > 0.07)
    assert [r["strokes"] for r in s["random_strokes_to_floor_runs"]] == [3, 4]
    assert s["random_strokes_to_floor"] == pytest.approx(3.5)
    h = study["objects"]["hammer"]["summary"]
    assert h["active_runs"] == h["random_runs"] == 2          # the failed run is counted
    assert h["active_failed"] == [{"seed": 1, "reason": "InputError: no stroke could be run"}]
    assert [r["strokes"] for r in h["active_strokes_to_floor_runs"]] == [2, 4]
    assert h["active_error_n"] == [1, 1, 0]
    assert h["active_error"][2] is None
    stf = study["strokes_to_floor"]
    # over all four runs: active (2 + 2 + 2 + 4) / 4, random (3 + 4 + 4 + 4) / 4
    assert stf["active_mean"] == pytest.approx(2.5)
    assert stf["random_mean"] == pytest.approx(3.75)
    assert stf["ratio_of_means"] == pytest.approx(2.5 / 3.75)
    assert stf["runs"] == {"active": 4, "random": 4}
    assert stf["failed"] == {"active": 1, "random": 0}
    assert not stf["met"]
    ct = study["cork_trivet"]
    # per run first: min(0.05, 0.04) and min(0.07, 0.06) on the reference-unexplored points
    assert ct["best_of_2_3_per_run"] == pytest.approx([0.04, 0.06])
    assert ct["best_of_2_3_active"] == pytest.approx(0.05)
    assert ct["runs_under_target"] == 1
    assert not ct["met"]                             # a mean of 0.05 is not under 0.05
    targets = st.active_targets(study)
    assert [t[1] for t in targets] == [False, False]
    assert "ratio 0.67" in targets[0][2]
    assert "failed runs 1 / 0" in targets[0][2]
    json.dumps(study, allow_nan=False)                # JSON-ready, no NaN


def test_a_failed_cork_run_fails_its_target():
    rows = _rows([[0.12, 0.03, 0.02], None], [[0.13, 0.11, 0.09], [0.1, 0.1, 0.1]], 0.08)
    study = {"budget": 3, "tolerance": 0.01,
             "objects": {"cork_trivet": {"seeds": rows, "summary": st._summary(rows, 3, 0.01)}}}
    st._strokes_summary(study)
    ct = study["cork_trivet"]
    assert ct["best_of_2_3_per_run"][0] == pytest.approx(0.03)
    assert ct["best_of_2_3_per_run"][1] is None
    assert ct["best_of_2_3_active"] == pytest.approx(0.03)   # the one run that ran is fine
    assert not ct["met"]                                      # ... but one run failed
    rows[1] = _rows([[0.12, 0.04, 0.02]], [[0.1, 0.1, 0.1]], 0.08)[0]
    study["objects"]["cork_trivet"]["summary"] = st._summary(rows, 3, 0.01)
    st._strokes_summary(study)
    assert study["cork_trivet"]["met"]        # 0.03 / 0.03 < 0.05; colour-only 0.14 >= 0.05


def test_targets_not_measured_without_objects():
    targets = st.active_targets({"budget": 2, "objects": {}})
    assert [t[1] for t in targets] == [False, False]
    assert all("not measured" in t[2] for t in targets)


def test_section_writes_pngs_and_report_lists_them(tmp_path):
    study = _study()
    items = st.write_active_section(study, tmp_path / "out")
    names = [p.rsplit("/", 1)[-1] for p, _ in items]
    assert names == ["active_cork_trivet.png", "active_hammer.png",
                     "active_strokes_to_floor.png", "active_grasp_success.png"]
    for p, caption in items:
        with open(p, "rb") as fh:
            assert fh.read(8) == PNG_MAGIC
        assert caption
    assert "1/10 vs 4/10 (not planned 2 / 0" in items[-1][1]
    assert "strokes to floor per run, mean: active 2.00, random 3.50" in items[0][1]
    assert "active seed 1 failed: InputError: no stroke could be run" in items[1][1]
    assert "ratio 0.67" in items[2][1]
    path = write_report(str(tmp_path / "out"), {"description": "t", "active_study": study},
                        images={st.SECTION: items}, targets=st.active_targets(study))
    text = open(path).read()
    assert text.count("data:image/png;base64,") == 4
    assert st.SECTION in text
    assert "NOT met" in text
    assert not re.search(r"class='pass'>met", text)      # neither target is met here


def test_section_without_grasps_or_objects(tmp_path):
    study = _study()
    del study["grasps"]
    assert len(st.write_active_section(study, tmp_path)) == 3
    assert st.write_active_section({"budget": 2, "objects": {}}, tmp_path) == []


def _args(*extra):
    return build_parser().parse_args(["experiment", "active", "-o", "unused", *extra])


def test_cli_errors():
    with pytest.raises(InputError, match="--seeds must be in"):
        _args("--seeds", "0").func(_args("--seeds", "0"))
    with pytest.raises(InputError, match="--budget must be in"):
        _args("--budget", "40").func(_args("--budget", "40"))
    a = _args("--objects", "no_such_thing")
    with pytest.raises(InputError, match="unknown object 'no_such_thing'"):
        a.func(a)
    a = _args("--grasp-objects", "nope")
    with pytest.raises(InputError, match="--grasp-objects: unknown object"):
        a.func(a)
    with pytest.raises(InputError, match="integer in"):
        st.run_active_study([], seeds=0, budget=2)


def test_paper_path_still_parses():
    from fgrasp_app.experiment.commands import run_experiment

    a = build_parser().parse_args(["experiment", "paper", "-o", "x", "--seed", "3"])
    assert a.func is run_experiment
    assert a.which == "paper"
    assert a.seed == 3


def test_partial_reports_count_failed_runs_and_failed_objects(monkeypatch):
    """The study's partial result after each object carries the same failure
    accounting as the final one: a run with no stroke counts as never reaching the
    floor, and an object whose capture failed on every seed stays in, failed."""
    objs = {
        "cork_trivet": _rows([[0.12, 0.04, 0.03], None],
                             [[0.13, 0.11, 0.09], [0.12, 0.10, 0.08]], [0.08, 0.06]),
        "hammer": [{"seed": s, "error": "RuntimeError: no capture",
                    "active": {"error": "no capture: RuntimeError: no capture"},
                    "random": {"error": "no capture: RuntimeError: no capture"}}
                   for s in range(2)],
    }
    stages = []

    def run_object(name, seeds, budget, bar, references=None):
        bar.stage(f"{name}: capture")
        stages.append(name)
        bar.advance(seeds)
        return name, {"seeds": objs[name]}

    monkeypatch.setattr(st, "_run_object", run_object)
    partials = []
    res = st.run_active_study(["cork_trivet", "hammer"], seeds=2, budget=3, grasp_objects=(),
                              progress=False, on_object=partials.append)
    assert stages == ["cork_trivet", "hammer"]
    assert [list(p["objects"]) for p in partials] == [["cork_trivet"],
                                                       ["cork_trivet", "hammer"]]
    assert all(p["partial"] for p in partials)
    assert "partial" not in res
    first = partials[0]["strokes_to_floor"]
    assert first["runs"] == {"active": 2, "random": 2}
    assert first["failed"] == {"active": 1, "random": 0}
    assert partials[0]["cork_trivet"]["best_of_2_3_per_run"][1] is None
    assert not partials[0]["cork_trivet"]["met"]
    final = res["strokes_to_floor"]
    # the hammer's two failed captures: both methods' runs fail, each counted as never
    assert final["runs"] == {"active": 4, "random": 4}
    assert final["failed"] == {"active": 3, "random": 2}
    h = res["objects"]["hammer"]["summary"]
    assert [f["seed"] for f in h["failed_seeds"]] == [0, 1]
    assert h["floor_error"] is None
    assert h["ratio"] == 1.0                          # never / never
    assert {r["reason"] for r in h["active_strokes_to_floor_runs"]} == {
        "no capture: RuntimeError: no capture"}
    assert [r["strokes"] for r in h["active_strokes_to_floor_runs"]] == [4, 4]
    assert partials[1]["strokes_to_floor"] == final
    json.dumps(res, allow_nan=False)


def test_the_grasp_study_starts_from_the_estimation_runs_capture_and_stroke(monkeypatch):
    """An object and seed the estimation study ran already: its capture and one-stroke
    estimate are taken over (a fresh world of the same seed gives the same ones), not
    simulated again; any other seed captures and strokes as before."""
    from types import SimpleNamespace

    import grasp_service.planner
    import meshing
    import robot_bridge.active_exploration as exploration
    import robot_bridge.sim.pybullet_backend as pybullet_backend

    calls = []

    class Robot:
        def __init__(self, name, seed):
            self.spec = SimpleNamespace(name=name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            pass

        def capture(self, views):
            calls.append("capture")
            return "fresh cloud"

        def object_pose(self):
            return np.eye(4)

        def reset(self, seed):
            calls.append(f"reset {seed}")

        def execute(self, grasp):
            return SimpleNamespace(success=grasp.endswith("held"))

    def one_stroke(robot, cloud, spec, T, seed):
        calls.append(f"stroke on {cloud}")
        return f"estimate of {cloud}", None

    def explore_to_grasp(robot, *, cloud, **kw):
        calls.append(f"explore from {cloud}")
        return SimpleNamespace(grasps=["e2g held"], steps=[1, 2])

    monkeypatch.setattr(pybullet_backend, "PybulletBackend", Robot)
    monkeypatch.setattr(st, "_one_stroke", one_stroke)
    monkeypatch.setattr(meshing, "reconstruct", lambda est, seed: est)
    monkeypatch.setattr(grasp_service.planner, "plan", lambda mesh, **kw: SimpleNamespace(
        grasps=[f"{mesh} held", f"{mesh} dropped"]))
    monkeypatch.setattr(exploration, "explore_to_grasp", explore_to_grasp)
    bar = SimpleNamespace(stage=lambda *a: None, advance=lambda *a: None,
                          write=lambda *a: None, callback=lambda *a: None)
    out = st._grasp_study(["hammer"], 2, 2, bar, top=2,
                          references={("hammer", 0): ("kept cloud", "kept estimate")})
    assert calls == ["reset 0", "explore from kept cloud",                      # seed 0
                     "capture", "stroke on fresh cloud", "reset 1", "explore from fresh cloud"]
    g = out["hammer"]
    assert (g["one_stroke"]["success"], g["one_stroke"]["trials"]) == (2, 4)
    assert (g["explore_to_grasp"]["success"], g["explore_to_grasp"]["not_planned"]) == (2, 2)
    assert g["strokes"] == [2, 2]
