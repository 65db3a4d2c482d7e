"""The paper experiment's parts: its options, scoring, targets, grasp selection and trials.
The study end to end (README.md's ``fgrasp experiment paper --quick``, test-sized) is
``tests/test_readme_paper.py``."""

import json

import numpy as np
import pytest

from fgrasp_app.cli import main
from fgrasp_app.experiment.scoring import count_materials, score_estimate


@pytest.mark.parametrize(("argv", "expected"), [
    ([], {}),
    (["--meshing", "first-release"], "legacy"),
    (["--json"], {}),
])
def test_the_meshing_option_reaches_the_mesh_requests(tmp_path, monkeypatch, capsys, argv,
                                                      expected):
    import contextlib

    from fgrasp_app.experiment import commands, paper
    from meshing.reconstruct import LEGACY_OPTIONS

    seen = {}

    def fake_run_paper(client, backend, out_dir, *, config, **kwargs):
        seen["mesh_options"] = config.mesh_options
        return {"objects": {}, "targets": []}

    monkeypatch.setattr(paper, "run_paper", fake_run_paper)
    monkeypatch.setattr(commands, "local_service",
                        lambda **kw: contextlib.nullcontext(object()))
    assert main(["experiment", "paper", "--quick", "-o", str(tmp_path / "o"), *argv]) == 0
    assert seen["mesh_options"] == (dict(LEGACY_OPTIONS) if expected == "legacy" else {})
    if "--json" in argv:        # the metrics run_paper returned, as JSON on stdout
        assert json.loads(capsys.readouterr().out) == {"objects": {}, "targets": []}


def test_count_materials():
    assert count_materials(np.array([0.4, 0.4, 0.4])) == 1
    assert count_materials(np.array([0.1, 0.9, 0.1, 0.5])) == 3
    assert count_materials(np.array([])) == 0


def test_scores_of_a_perfect_estimate_are_perfect():
    from friction_model import EstimatedCloud, HapticTrace, PointCloud
    from robot_bridge.objects.geometry import sample_surface, true_friction
    from robot_bridge.objects.library import load_object

    spec = load_object("sandpaper_board")
    T = spec.world_from_object()
    xyz, _, _ = sample_surface(spec, 2000, seed=0, world_from_object=T)
    mu = true_friction(spec, xyz, world_from_object=T)
    est = EstimatedCloud(PointCloud(xyz, np.full((len(xyz), 3), 0.5)), mu,
                         np.full(len(xyz), 1e-4), np.zeros(len(xyz), int),
                         np.arange(len(xyz)) % 2 == 0)
    trace = HapticTrace(xyz[:50], np.ones(50), np.ones(50), np.arange(50.0))
    s = score_estimate(spec, T, est, trace, materials_found=2)
    assert s.mae_explored == pytest.approx(0.0, abs=1e-12)
    assert s.mae_unexplored == pytest.approx(0.0, abs=1e-12)
    assert s.within_2sd == 1.0
    assert s.materials_true == 3   # board, sandpaper, paper
    # shift the estimate by 0.1 everywhere: the MAE says so, the tiny SD is not honest
    worse = EstimatedCloud(est.cloud, mu + 0.1, est.mu_var, est.region, est.explored)
    s2 = score_estimate(spec, T, worse, trace, materials_found=2)
    assert s2.mae_unexplored == pytest.approx(0.1)
    assert s2.within_2sd == 0.0


# ---------------------------------------------------------------------- no truth, no gaps
class _Reply:
    def __init__(self, data, header=None):
        self.data, self.header = data, header or {}


class _NoMaterialClient:
    """A grasp service whose estimate finds no material; records the plans asked for."""

    def __init__(self):
        import trimesh

        from friction_model import EstimatedCloud, PointCloud
        from meshing.friction_mesh import FrictionMesh

        rng = np.random.default_rng(0)
        xyz = rng.uniform([0.45, -0.05, 0.0], [0.55, 0.05, 0.03], (500, 3))
        est = EstimatedCloud(PointCloud(xyz, np.full((500, 3), 0.5)), np.full(500, 0.4),
                             np.full(500, 0.2), np.zeros(500, int), np.zeros(500, bool))
        self.est = est.to_ply()
        box = trimesh.creation.box([0.1, 0.1, 0.03])
        box.apply_translation([0.5, 0.0, 0.015])
        self.mesh_ply = FrictionMesh.uniform(box, 0.4, 0.04).to_ply()
        self.modes = []

    def estimate(self, cloud, trace, *, seed):
        return _Reply(self.est, {"summary": {"materials": []}})

    def mesh(self, data, **options):
        return _Reply(self.mesh_ply)

    def plan(self, data, *, friction, n_samples, top_k, seed, max_tilt):
        self.modes.append(friction)
        return {"grasps": [], "n_valid": 0, "rejections": {"collision": n_samples}}


class _StillRobot:
    """A backend that captures a few points and returns a flat stroke; never executes."""

    def __init__(self, name, seed):
        from robot_bridge.objects.library import load_object

        self.spec = load_object(name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def object_pose(self):
        return self.spec.world_from_object()

    def capture(self, views):
        from friction_model import PointCloud

        return PointCloud(np.zeros((10, 3)), np.zeros((10, 3)))

    def explore(self, start, end, *, normal_force, press_direction):
        from friction_model import HapticTrace

        assert press_direction[2] < -0.99              # the book's top, pressed down
        xyz = np.linspace(start, end, 20)
        return HapticTrace(xyz, np.full(20, 2.0), np.full(20, 5.0), np.arange(20.0))

    def reset(self, seed=None):
        pass

    def execute(self, grasp, *, grasp_force):
        raise AssertionError("no grasp was planned")


def test_no_estimated_material_means_no_uniform_guess_never_the_true_maximum():
    from fgrasp_app.experiment.runner import RunConfig, run_object

    client = _NoMaterialClient()
    run = run_object("book", client, _StillRobot, RunConfig(seed=0, top=3))
    assert run.uniform_mu is None
    assert not any(m.startswith("uniform") for m in client.modes)
    assert client.modes == ["estimated", "lcb:2"]
    assert run.plans["uniform"] == run.plans["uniform_low_side"] == []
    assert "no uniform guess" in run.plan_summaries["uniform"]["not_planned"]
    study = run.study()
    assert study["uniform"] == {"success": 0, "trials": 0, "requested": 3, "rate": 0.0}


def _metric_row(mae_unexplored, *, n=1000, w2=0.95, sd=0.05, ratio=2.0):
    return {"mae_explored": 0.02, "mae_unexplored": mae_unexplored, "within_2sd": w2,
            "sd_touched": sd, "sd_untouched": sd * ratio, "sd_untouched_over_touched": ratio,
            "materials_true": 2, "materials_found": 2, "materials_touched": 2,
            "all_materials_touched": True, "n_points": n}


def test_targets_fail_on_missing_values_and_failed_objects():
    from fgrasp_app.experiment.paper import _failed_metrics, evaluate_targets

    good = {"objects": {"book": _metric_row(0.03), "hammer": _metric_row(0.04)},
            "seconds_total": 100.0}
    t = {text: met for text, met, _ in evaluate_targets(good, quick=False)}
    assert all(t.values()), t
    # a missing unexplored MAE (every point explored) is not a pass
    missing = {"objects": {"book": _metric_row(None), "hammer": _metric_row(0.04)},
               "seconds_total": 100.0}
    res = evaluate_targets(missing, quick=False)
    assert not res[0][1]
    assert "over or missing: book -" in res[0][2]
    # a failed object fails every estimation target, with its reason counted
    failed = {"objects": {"book": _metric_row(0.03),
                          "hammer": _failed_metrics({"seed": 0, "error": "InputError",
                                                     "message": "stroke missed"}, 3.0)},
              "seconds_total": 100.0}
    res = evaluate_targets(failed, quick=False)
    assert [met for _, met, _ in res[:3]] == [False, False, False]
    assert "1 object(s) failed, counted as failures: hammer" in res[1][2]
    assert failed["within_2sd_overall"] == pytest.approx(0.95)
    # a case-study object whose grasp run failed fails its grasp targets
    case = {"objects": {"yellow_mug": _metric_row(0.03)}, "grasp_study": {},
            "seconds_total": 100.0}
    grasp = [r for r in evaluate_targets(case, quick=False) if r[0].startswith("yellow_mug")]
    assert len(grasp) == 2
    assert not any(met for _, met, _ in grasp)
    assert "no grasp study" in grasp[0][2]


def test_repeatability_keeps_failed_runs_missing():
    from types import SimpleNamespace

    from fgrasp_app.experiment.paper import _repeatability
    from robot_bridge.objects.library import load_object

    spec = load_object("sandpaper_board")

    def run(est_low, est_high):
        pm = [{"mu_true": float(min(spec.mu)), "mu_est": est_low},
              {"mu_true": float(max(spec.mu)), "mu_est": est_high}]
        return SimpleNamespace(spec=spec, score=SimpleNamespace(per_material=pm))

    fail = {"seed": 1, "error": "InputError", "message": "no contact"}
    rep = _repeatability([run(0.32, 0.98), None, run(0.28, float("nan"))], [0, 1, 2], [fail])
    assert (rep["runs"], rep["runs_ok"], rep["failed"]) == (3, 2, [fail])
    low, *middle, high = rep["per_material"]
    for m in middle:                                 # materials no run estimated
        assert (m["estimates"], m["mean"], m["n"]) == ([None] * 3, None, 0)
    assert low["estimates"] == [0.32, None, 0.28]
    assert low["mean"] == pytest.approx(0.30)
    assert low["n"] == 2
    assert high["estimates"] == [0.98, None, None]      # NaN is missing, not a value
    assert high["sd"] is None


def _top_down_grasp(T, z_object: float, width: float = 0.066):
    """A grasp across the yellow mug's body at height ``z_object`` (object frame), closing
    along y, approaching straight down."""
    from grasp_service.grasp import Grasp

    centre = T[:3, :3] @ np.array([0.0, 0.0, z_object]) + T[:3, 3]
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    pose[:3, 3] = centre
    contacts = centre + np.array([[0.0, -width / 2, 0.0], [0.0, width / 2, 0.0]])
    return Grasp(pose, width, contacts, np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]),
                 np.array([0.5, 0.5]), np.zeros(2), 0.01, "uniform:0.5")


def test_low_side_grasps_keep_both_pads_off_other_materials():
    from fgrasp_app.experiment.runner import pad_parts, select_low_side
    from robot_bridge.objects.library import load_object

    spec = load_object("yellow_mug")      # rubber band z 0.055-0.085 round a glazed body
    T = spec.world_from_object()
    band = spec.part_names.index("rubber_band")
    # contacts on the glaze 3 mm above the band: the fingertips, 7.5 mm further down, on it
    edge = _top_down_grasp(T, 0.088)
    high = _top_down_grasp(T, 0.100)      # the pads from 92.5 mm up: glaze only
    on_band = _top_down_grasp(T, 0.070)
    assert band in pad_parts(spec, T, edge)
    assert band not in pad_parts(spec, T, high)
    assert all(spec.mu[k] == spec.mu.min() for k in pad_parts(spec, T, high))
    assert band in pad_parts(spec, T, on_band)
    assert select_low_side(spec, T, [on_band, edge, high], 5) == [high]
    assert select_low_side(spec, T, [on_band, edge, high], 0) == []


@pytest.mark.slow
def test_trials_in_two_worlds_give_the_outcomes_of_one():
    """RunConfig(trial_processes=2) runs every other trial in a second pybullet world:
    each outcome (held or the stage that failed, the slip) is that of the trials run one
    after another on the robot that captured first."""
    from fgrasp_app.experiment.runner import RunConfig, _run_trials
    from robot_bridge.sim.pybullet_backend import PybulletBackend
    from tests.robot_bridge.grasps import top_grasp

    # on the band, on the glaze, in the air: one holds and two fail; with two worlds the
    # second runs in the other one
    jobs = [("estimated", top_grasp(0.5, 0.0, 0.075)), ("lcb", top_grasp(0.5, 0.0, 0.098)),
            ("uniform", top_grasp(0.5, 0.12, 0.075))]
    outcomes = []
    with PybulletBackend("yellow_mug", seed=0) as robot:
        robot.capture(1)        # the world has been used before the trials, as in a run
        for processes in (1, 2):
            cfg = RunConfig(seed=0, grasp_force=8.0, trial_processes=processes)
            outcomes.append(_run_trials("yellow_mug", robot, jobs, cfg, lambda stage: None))
    one, two = outcomes
    assert [r.grasp is g for r, (_, g) in zip(one, jobs, strict=True)] == [True] * len(jobs)
    assert [(r.success, r.stage) for r in one] == [(r.success, r.stage) for r in two]
    np.testing.assert_allclose([r.displacement for r in one], [r.displacement for r in two],
                               atol=1e-9)
    assert [r.success for r in one] == [True, False, False]
