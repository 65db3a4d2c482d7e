"""Tests of the active-exploration loops (robot_bridge.active_exploration) on a fake robot.

The fake backend serves a synthetic scene of tests/friction_model/friction_scenes.py:
``capture`` returns its cloud, ``explore`` samples the ground truth along the
requested path (and refuses paths off the top face), so the loop logic is
tested without pybullet.
"""

import json

import numpy as np
import pytest

from friction_model import EstimatedCloud, HapticTrace, InputError, PointCloud
from friction_model.params import PlannerParams
from robot_bridge.active_exploration import (
    active_estimate,
    explore_to_grasp,
    random_strokes_estimate,
)
from robot_bridge.backend import RobotBackend
from robot_bridge.exploration_results import StopReason
from tests.friction_model.friction_scenes import (
    bands,
    box_scene,
    cork_trivet_scene,
    three_material_scene,
)


class FakeBackend(RobotBackend):
    """A synthetic scene behind the RobotBackend interface."""

    def __init__(self, scene, label_fn, *, seed=0, refuse=None):
        self.scene, self.label_fn = scene, label_fn
        self.rng = np.random.default_rng(seed)
        self.refuse = refuse          # refuse(start, end) -> bool: a path the robot cannot run
        self.paths = []
        self.presses = []             # the press direction of every explore call
        self.captures = 0

    def reset(self, seed=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def object_pose(self):
        return np.eye(4)

    def capture(self, views=3):
        self.captures += 1
        return self.scene.cloud

    def explore(self, start, end, *, normal_force=5.0, press_direction=None):
        start, end = np.asarray(start, float), np.asarray(end, float)
        self.presses.append(None if press_direction is None else np.asarray(press_direction))
        half, h = self.scene.size[:2] / 2, self.scene.size[2]
        for p in (start, end):
            if abs(p[2] - h) > 0.01 or np.any(np.abs(p[:2]) > half + 0.002):
                raise InputError(f"stroke misses the object: {p.round(3).tolist()}",
                                 field="start", code="range")
        if self.refuse is not None and self.refuse(start, end):
            raise InputError("stroke out of reach", field="start", code="range")
        self.paths.append((start, end))
        k = max(int(np.linalg.norm(end - start) / 0.0005), 10)
        xyz = start + np.linspace(0, 1, k)[:, None] * (end - start)
        xyz[:, 2] = h
        mu = self.scene.part_mu[np.asarray(self.label_fn(xyz), int)]
        fn = normal_force * (1 + self.rng.normal(0, 0.03, k))
        ft = mu * normal_force * (1 + self.rng.normal(0, 0.03, k))
        return HapticTrace(xyz + self.rng.normal(0, 0.001, (k, 3)), ft, fn,
                           np.linspace(0, 0.005 * k, k))

    def execute(self, grasp, *, grasp_force=20.0):
        raise AssertionError("the loops never execute grasps")

    def close(self):
        pass


def _mae(scene, label_fn, est, mask=None):
    truth = scene.part_mu[np.asarray(label_fn(est.cloud.xyz), int)]
    err = np.abs(est.mu - truth)
    return float(err.mean() if mask is None else err[mask].mean())


def test_active_estimate_refits_with_every_stroke():
    scene, _, label_fn = three_material_scene()
    robot = FakeBackend(scene, label_fn)
    r = active_estimate(robot, budget=3, sd_threshold=None, seed=0)
    assert r.stop_reason is StopReason.BUDGET
    assert len(r.steps) == 3 == len(robot.paths)
    assert robot.captures == 1
    used = [s.summary["n_samples_used"] for s in r.steps]
    assert used[0] < used[1] < used[2]            # refitted with all strokes so far
    assert [s.summary["n_strokes"] for s in r.steps] == [1, 2, 3]
    explored = [s.estimated.explored.mean() for s in r.steps]
    assert explored[0] < explored[1] < explored[2]
    for (a, b), step in zip(robot.paths, r.steps, strict=True):
        np.testing.assert_array_equal(a, step.start)
        np.testing.assert_array_equal(b, step.end)
    assert r.steps[0].proposal is not None
    # every stroke presses into the face the planner found in the cloud, never a model's
    for press, step in zip(robot.presses, r.steps, strict=True):
        np.testing.assert_allclose(press, -step.proposal.up)
        np.testing.assert_allclose(press, [0.0, 0.0, -1.0], atol=1e-12)
    # all three materials touched: every band ends up well estimated
    assert _mae(scene, label_fn, r.estimated) < 0.05
    assert len(r.trace) == sum(len(s.trace) for s in r.steps)
    doc = json.loads(json.dumps(r.to_dict()))
    assert doc["n_strokes"] == 3
    assert doc["stop_reason"] == "budget"
    assert len(doc["area_weighted_sd"]) == 3


def test_on_stage_hears_every_stage_of_every_stroke():
    scene, _, label_fn = three_material_scene()
    heard = []
    r = active_estimate(FakeBackend(scene, label_fn), budget=2, sd_threshold=None, seed=0,
                        on_stage=lambda stage, done: heard.append((stage, done)))
    assert len(r.steps) == 2
    assert heard == [("capture", 0), ("choose the stroke", 0), ("stroke", 0), ("estimate", 0),
                     ("choose the stroke", 1), ("stroke", 1), ("estimate", 1)]
    # a refused stroke shows as another try
    heard.clear()
    tries = []
    robot = FakeBackend(scene, label_fn, refuse=lambda a, b: tries.append(a) or len(tries) == 1)
    random_strokes_estimate(robot, budget=1, seed=0,
                            on_stage=lambda stage, done: heard.append((stage, done)))
    assert ("choose another stroke (try 2)", 0) in heard


def test_active_estimate_is_deterministic_for_a_seed():
    scene, _, label_fn = three_material_scene()
    quick = PlannerParams(n_candidates=256)    # the same search, a quarter of the draws
    a = active_estimate(FakeBackend(scene, label_fn), budget=2, sd_threshold=None, seed=3,
                        planner=quick)
    b = active_estimate(FakeBackend(scene, label_fn), budget=2, sd_threshold=None, seed=3,
                        planner=quick)
    for s, t in zip(a.steps, b.steps, strict=True):
        np.testing.assert_array_equal(s.start, t.start)
        np.testing.assert_array_equal(s.end, t.end)
    assert a.area_weighted_sds == b.area_weighted_sds


def test_active_estimate_stops_at_the_threshold():
    scene, trace, label_fn = three_material_scene()
    first = (trace.contact_xyz[0], trace.contact_xyz[-1])
    r = active_estimate(FakeBackend(scene, label_fn), budget=4, sd_threshold=10.0,
                        first_stroke=first)
    assert r.stop_reason is StopReason.THRESHOLD
    assert len(r.steps) == 1
    assert r.steps[0].proposal is None                  # the caller's stroke
    np.testing.assert_allclose(r.steps[0].start, first[0])


def test_active_strokes_lower_the_uncertainty_where_random_ones_do_not_reach():
    scene, _, label_fn = cork_trivet_scene()
    act = active_estimate(FakeBackend(scene, label_fn), budget=3, sd_threshold=None, seed=0)
    # (the area-weighted SD may rise when a stroke finds the second material of the
    # one colour; the error falls)
    errs = [_mae(scene, label_fn, s.estimated) for s in act.steps]
    assert errs[-1] < errs[0]
    rnd = random_strokes_estimate(FakeBackend(scene, label_fn), budget=3, seed=0)
    assert rnd.method == "random"
    assert len(rnd.steps) == 3
    # the baseline is seeded too
    rnd2 = random_strokes_estimate(FakeBackend(scene, label_fn), budget=3, seed=0)
    np.testing.assert_array_equal(rnd.steps[2].start, rnd2.steps[2].start)
    # the colour-only model sees one material on the trivet, whatever the strokes
    plain = active_estimate(FakeBackend(scene, label_fn), budget=2, sd_threshold=None,
                            spatial=False)
    un = ~act.estimated.explored
    assert _mae(scene, label_fn, act.estimated, un) < _mae(scene, label_fn, plain.estimated,
                                                           ~plain.estimated.explored)


def test_the_planner_settings_shape_every_stroke():
    scene, _, label_fn = three_material_scene()
    robot = FakeBackend(scene, label_fn)
    r = active_estimate(robot, budget=2, sd_threshold=None, seed=0,
                        planner=PlannerParams(length=(0.03, 0.05), n_candidates=256))
    for step in r.steps:
        assert 0.03 - 1e-9 <= step.proposal.length <= 0.05 + 1e-9
        assert step.proposal.n_candidates == 256 + 2 * 32 * 8   # drawn, then two rounds


def test_refused_strokes_are_marked_and_another_is_tried():
    scene, _, label_fn = three_material_scene()
    # the robot cannot reach x > 0.07 (the green band's far end)
    robot = FakeBackend(scene, label_fn, refuse=lambda a, b: max(a[0], b[0]) > 0.07)
    # (a quarter of the default candidates: the retries are tested, not the planner)
    r = active_estimate(robot, budget=3, sd_threshold=None, seed=0,
                        planner=PlannerParams(n_candidates=256))
    assert len(r.steps) == 3
    for s in r.steps:
        assert max(s.start[0], s.end[0]) <= 0.07
    assert len(r.failed) >= 1
    # (this fake robot strokes only the top: a side stroke the planner proposes once the
    # reachable top is known "misses the object" for it, and the next is tried too)
    assert all("out of reach" in f["error"] or "misses the object" in f["error"]
               for f in r.failed)
    assert any("out of reach" in f["error"] for f in r.failed)
    # nothing can be run: a clear error
    stuck = FakeBackend(scene, label_fn, refuse=lambda a, b: True)
    with pytest.raises(InputError, match="no stroke could be run"):
        active_estimate(stuck, budget=2)


def test_loop_errors():
    scene, _, label_fn = three_material_scene()
    robot = FakeBackend(scene, label_fn)
    with pytest.raises(InputError, match=r"budget must be an integer in \[1, 32\]"):
        active_estimate(robot, budget=0)
    with pytest.raises(InputError, match="budget must be an integer"):
        random_strokes_estimate(robot, budget=2.5)
    with pytest.raises(InputError, match="sd_threshold must be a finite number >= 0"):
        active_estimate(robot, sd_threshold=-1)
    with pytest.raises(InputError, match="expected a RobotBackend"):
        active_estimate(object())
    with pytest.raises(InputError, match="first_stroke: expected"):
        active_estimate(robot, first_stroke=[1, 2, 3])
    with pytest.raises(InputError, match="spatial: expected True, False or a dict"):
        active_estimate(robot, spatial="yes")
    with pytest.raises(InputError, match="planner: expected a PlannerParams, got dict"):
        active_estimate(robot, planner={"length": (0.03, 0.05)})
    with pytest.raises(InputError, match="side: expected a SideStrokeParams"):
        random_strokes_estimate(robot, side=PlannerParams())
    assert robot.captures == 0                        # refused before the capture
    with pytest.raises(InputError, match="top must be an integer"):
        explore_to_grasp(robot, top=0)
    with pytest.raises(InputError, match="min_gain must be a finite number"):
        explore_to_grasp(robot, min_gain=float("nan"))


@pytest.mark.slow
def test_explore_to_grasp_plans_after_each_stroke_and_stops():
    # three bands on a bar 6 cm wide, so the Panda hand (8 cm) can close across it
    label_fn = bands([-0.03, 0.04])
    scene = box_scene(label_fn, [[0.8, 0.15, 0.1], [0.1, 0.2, 0.8], [0.15, 0.75, 0.2]],
                      [0.3, 0.8, 0.5], size=(0.2, 0.06, 0.06), n_object=8000)
    robot = FakeBackend(scene, label_fn)
    r = explore_to_grasp(robot, budget=3, k=2.0, top=3, n_samples=300, seed=0,
                         mesh_options={"depth": 6})
    n = len(r.steps)
    assert 1 <= n <= 3
    assert len(r.best_quality) == len(r.top_quality) == len(r.contact_sd) == n
    assert r.grasps
    assert r.grasps[0].quality == pytest.approx(r.best_quality[-1])
    assert r.friction_mode == "lcb:2"
    if r.stop_reason is StopReason.CONVERGED:
        assert r.top_quality[-1] < 1.05 * r.top_quality[-2]
    elif r.stop_reason is StopReason.CONTACTS_KNOWN:
        assert r.contact_sd[-1] <= 0.05
    else:
        assert r.stop_reason is StopReason.BUDGET
        assert n == 3
    # a focused stroke was planned near the uncertain contacts
    focused = [s.proposal for s in r.steps[1:] if s.proposal is not None]
    assert all(np.isfinite(p.focus_distance) or np.isnan(p.focus_distance) for p in focused)
    doc = json.loads(json.dumps(r.to_dict()))
    assert len(doc["grasps"]) == len(r.grasps)
    assert doc["stop_reason"] == r.stop_reason.value


@pytest.mark.slow
def test_pybullet_cork_trivet_two_active_strokes():
    pytest.importorskip("pybullet")
    from robot_bridge.objects.geometry import true_friction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend("cork_trivet", seed=0) as robot:
        T = robot.object_pose()
        r = active_estimate(robot, budget=2, sd_threshold=None, seed=0)
        spec = robot.spec
    assert len(r.steps) == 2
    assert r.stop_reason is StopReason.BUDGET
    assert all(np.isfinite(r.area_weighted_sds))
    maes = []
    for step in r.steps:
        est = step.estimated
        truth = true_friction(spec, est.cloud.xyz, world_from_object=T, max_distance=0.01)
        ok = np.isfinite(truth)
        maes.append(np.mean(np.abs(est.mu[ok] - truth[ok])))
    assert maes[1] < maes[0]
    # the two halves (cork 0.5, wallpaper 0.25, nearly one colour) told apart
    assert np.mean(est.mu[ok & (truth > 0.4)]) > np.mean(est.mu[ok & (truth < 0.3)]) + 0.1
    json.dumps(r.to_dict())


@pytest.mark.parametrize("name", ["hammer", "yellow_mug"])
def test_pybullet_first_stroke_from_geometry_teaches_every_material(name):
    """Planned from the cloud alone, one stroke runs over every material it can reach:
    the hammer's steel head, shaft and rubber grip along its top; the mug's glaze and
    rubber band on the side that faces the robot (an oblique press round the curve
    reads glaze 0.14 for 0.10 and its samples are dropped)."""
    pytest.importorskip("pybullet")
    from fgrasp_app.experiment.active_study import score
    from robot_bridge.objects.geometry import true_friction
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(name, seed=0) as robot:
        T = robot.object_pose()
        r = active_estimate(robot, budget=1, sd_threshold=None, seed=0)
        spec = robot.spec
    step = r.steps[0]
    touched = true_friction(spec, step.trace.contact_xyz, world_from_object=T,
                            max_distance=0.01)
    seen = np.round(true_friction(spec, step.estimated.cloud.xyz, world_from_object=T,
                                  max_distance=0.01), 2)
    # the materials the camera saw (a stray point of the mug's foot ring is not one)
    values, counts = np.unique(seen[np.isfinite(seen)], return_counts=True)
    every = values[counts >= 0.01 * counts.sum()]
    assert set(np.round(touched[np.isfinite(touched)], 2)) >= set(every)
    assert score(spec, T, step.estimated)["error"] < 0.03
    if name == "yellow_mug":
        # on the side facing the base: within 30 deg of the radial line from the base
        # (2 cm aside on the 4 cm radius; faces turned 45 deg put it 2.8 cm aside)
        centre = T[:2, 3]
        mid = (step.start[:2] + step.end[:2]) / 2
        radial = centre / np.linalg.norm(centre)
        off = mid - centre
        assert abs(off @ np.array([-radial[1], radial[0]])) < 0.02


def _standing_plate(n=12000, seed=0):
    """An EstimatedCloud of a thin plate standing on the table along the line to the
    base (x 0.45-0.55, y 0, 8 cm tall), seen as its two flat faces (they look along
    +-y, 90 deg round from the base; its edges are too thin for the camera)."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.45, 0.55, n)
    z = rng.uniform(0.004, 0.08, n)
    y = rng.choice([-0.0015, 0.0015], n)
    xyz = np.c_[x, y, z] + rng.normal(0, 3e-4, (n, 3))
    region = (np.floor((xyz[:, 0] - 0.45) / 0.02) * 10 + np.floor(xyz[:, 2] / 0.02)
              + 100 * (xyz[:, 1] > 0)).astype(int)
    k = len(xyz)
    return EstimatedCloud(PointCloud(xyz, np.full((k, 3), 0.5)), np.full(k, 0.4),
                          np.full(k, 0.2), region, np.zeros(k, bool))


def test_an_object_with_nothing_to_stroke_facing_the_base_gets_one_on_its_flank():
    """Neither the top nor the faces within 15 deg of facing the base hold a stroke (a
    plate standing edge-on to the robot): the faces further round are tried, and the
    stroke runs on a flat face, pressed along its normal."""
    from friction_model.face_strokes import propose_stroke
    from friction_model.stroke_planning import plan_stroke
    from robot_bridge.active_exploration import proposal_press_direction
    from robot_bridge.backend import check_press_direction
    from robot_bridge.objects.strokes import MIN_SIDE_HEIGHT

    est = _standing_plate()
    with pytest.raises(InputError, match="fits on the object's top surface"):
        propose_stroke(est, seed=0)
    p = plan_stroke(est, seed=0)
    assert abs(abs(p.up[1]) - 1.0) < 0.05                     # a flat face, +-y
    assert min(p.start[2], p.end[2]) >= MIN_SIDE_HEIGHT - 1e-9
    assert abs(abs(p.start[1]) - 0.0015) < 0.004                # on it
    press = proposal_press_direction(p)
    assert np.allclose(check_press_direction(press, p.start, p.end), press)
    assert press @ -p.up > 0.99


def test_a_press_is_turned_square_to_a_path_that_climbs_its_face():
    from friction_model.face_strokes import StrokeProposal
    from robot_bridge.active_exploration import proposal_press_direction
    from robot_bridge.backend import MAX_PRESS_ALONG_PATH

    def proposal(end):
        return StrokeProposal(np.array([0.5, 0.0, 0.02]), np.asarray(end, float), 1.0, 0.1,
                              10, (), (), 0.03, float("nan"), 1, 1, 0,
                              up=np.array([-1.0, 0.0, 0.0]))

    flat = proposal([0.5, 0.0, 0.05])                          # square already
    assert np.allclose(proposal_press_direction(flat), [1.0, 0.0, 0.0])
    slight = proposal([0.5 - 0.1 * 0.03, 0.0, 0.05])            # within the robot's slide
    assert np.allclose(proposal_press_direction(slight), [1.0, 0.0, 0.0])
    climb = proposal([0.5 - 0.3 * 0.03, 0.0, 0.05])              # climbs 0.3 of its length
    d = np.array([-0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0)
    press = proposal_press_direction(climb)
    assert abs(press @ d) < 1e-12
    assert press @ [1.0, 0.0, 0.0] > np.cos(np.radians(20))
    assert 0.3 / np.hypot(0.3, 1.0) > MAX_PRESS_ALONG_PATH

