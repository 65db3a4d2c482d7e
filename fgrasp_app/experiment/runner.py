"""One object through the whole pipeline, via the grasp service, scored against ground truth.

capture -> (service) estimate -> (service) mesh -> (service) plan x modes ->
trials in the simulator. The robot side runs here; estimation, meshing and
planning go through a :class:`grasp_service.client.GraspClient`, so the same
code measures a local or a remote service.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.checks import InputError
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.haptics import HapticTrace
from grasp_service.grasp import Grasp, grasps_from_dicts
from grasp_service.gripper import PandaHand
from meshing.friction_mesh import FrictionMesh
from robot_bridge.backend import DEFAULT_GRASP_FORCE, DEFAULT_NORMAL_FORCE, TrialResult
from robot_bridge.objects.geometry import raycast, true_friction
from robot_bridge.objects.library import load_object
from robot_bridge.objects.strokes import check_stroke, choose_stroke, hand_press_direction
from robot_bridge.objects.types import ObjectSpec

from .scoring import EstimationScore, score_estimate

__all__ = ["RunConfig", "ObjectRun", "run_object", "select_low_side", "pad_parts",
           "shifted_stroke"]

# Repeat runs move the stroke sideways by up to this much (m), like a person
# placing the finger again.
_STROKE_JITTER = 0.004
# Candidates kept from the uniform plan to find the best grasps on the low-friction side.
_LOW_SIDE_POOL = 200
# A finger pad touches what lies within this distance (m) of its first contact, closing.
_PAD_TOUCH = 0.001
# Pad samples across (x) and along (z) each finger's inner face.
_PAD_SAMPLES = (7, 15)


@dataclass(frozen=True)
class RunConfig:
    """Parameters of one object's run.

    Attributes
    ----------
    seed : int
        Seeds the simulator's noise, the stroke jitter, estimation and planning.
    views : int
        Camera viewpoints merged into the cloud.
    normal_force : float
        Stroke normal force, N.
    grasps : bool
        Run the grasp case study (plans in four modes, trials in the simulator).
    n_candidates : int
        Candidates per plan (the paper: 1000).
    top : int
        Grasps executed per mode.
    lcb_k : float
        ``k`` of the ``lcb:<k>`` mode.
    max_tilt : float or None
        Largest approach angle from straight down (rad) the planner may use:
        the rotate-and-hold test starts from a hand pointing down, and a grasp
        taken from the side turns the object about its contacts on the way there.
    grasp_force : float
        N.
    mesh_options : dict
        Keywords of :func:`meshing.reconstruct` sent with the mesh request;
        empty (the default) takes its defaults: FFT Poisson at a depth sized to
        the object and the finger pad, decimated.
        ``dict(meshing.reconstruct.LEGACY_OPTIONS)`` gives the first release's
        meshes (``fgrasp experiment paper --meshing first-release``); over the
        library's objects both hold the same share of grasps
        (benchmarks/bench_meshing_study.py).
    trial_processes : int
        1: the trials run one after another on the run's robot. 2 (pybullet only):
        every other trial runs at the same time in a second pybullet world of the
        same object built with the same seed; each trial starts from the settled
        world either way, so the outcomes are the same (tests/robot_bridge/
        test_experiment.py checks it) in about half the time on two cores.
    """

    seed: int = 0
    views: int = 3
    normal_force: float = DEFAULT_NORMAL_FORCE
    grasps: bool = True
    n_candidates: int = 1000
    top: int = 5
    lcb_k: float = 2.0
    max_tilt: float | None = 0.6
    grasp_force: float = DEFAULT_GRASP_FORCE
    mesh_options: dict = field(default_factory=dict)
    trial_processes: int = 1


#: The grasp study's modes, in the order their trials run.
_MODES = ("uniform", "uniform_low_side", "estimated", "lcb")


@dataclass(eq=False)
class ObjectRun:
    """Everything one run produced."""

    name: str
    seed: int
    spec: ObjectSpec
    world_from_object: np.ndarray
    trace: HapticTrace
    estimated: EstimatedCloud
    summary: dict
    score: EstimationScore
    mesh: FrictionMesh | None = None
    plans: dict[str, list[Grasp]] = field(default_factory=dict)
    trials: dict[str, list[TrialResult]] = field(default_factory=dict)
    uniform_mu: float | None = None     # None: no material estimated, no uniform guess
    plan_summaries: dict[str, dict] = field(default_factory=dict)
    stage_seconds: dict[str, float] = field(default_factory=dict)
    top: int = 0                        # grasps asked for per mode

    def study(self) -> dict:
        """Return ``{mode: {"success", "trials", "requested", "rate"}}``: successes,
        trials run, trials asked for (``top``), and the rate over those asked for (a
        grasp the planner did not give counts as a failure)."""
        out = {}
        for mode, ts in self.trials.items():
            k = int(sum(t.success for t in ts))
            req = max(self.top, len(ts))
            out[mode] = {"success": k, "trials": len(ts), "requested": req,
                         "rate": k / req if req else None}
        return out

    def failures(self) -> dict:
        """Return ``{mode: {stage: count}}`` of the failed trials."""
        out = {}
        for mode, ts in self.trials.items():
            stages: dict[str, int] = {}
            for t in ts:
                if not t.success:
                    stages[t.stage.value] = stages.get(t.stage.value, 0) + 1
            out[mode] = stages
        return out


def shifted_stroke(spec: ObjectSpec, world_from_object: np.ndarray, seed: int):
    """Return the library's stroke for ``spec``, moved sideways by a seeded jitter
    (none for seed 0) when the moved stroke still lies on the object."""
    start, end = choose_stroke(spec, world_from_object)
    if seed == 0:
        return start, end
    rng = np.random.default_rng(seed)
    d = end - start
    side = np.cross(d / np.linalg.norm(d), [0.0, 0.0, 1.0])
    if np.linalg.norm(side) < 1e-6:
        return start, end
    side /= np.linalg.norm(side)
    shift = rng.uniform(-_STROKE_JITTER, _STROKE_JITTER) * side
    s2, e2 = start + shift, end + shift
    try:
        check_stroke(spec, s2, e2, world_from_object)
    except InputError:  # the moved stroke leaves the face: keep the library's
        return start, end
    return s2, e2


def pad_parts(spec: ObjectSpec, world_from_object: np.ndarray, grasp: Grasp,
              hand: PandaHand | None = None) -> set[int]:
    """Return the parts of the true object the grasp's two finger pads touch.

    Each finger's inner face (the hand model's finger box: ``finger_size[0]``
    wide, from the palm's face to the tip) is sampled on a grid and moved in
    along the closing axis from the opening the hand approaches with; the
    finger stops at its first touch, and its pad touches what lies within
    :data:`_PAD_TOUCH` of that.
    """
    hand = hand or PandaHand()
    xs = np.linspace(-0.5, 0.5, _PAD_SAMPLES[0]) * hand.finger_size[0]
    zs = hand.finger_z + np.linspace(-0.5, 0.5, _PAD_SAMPLES[1]) * hand.finger_size[2]
    X, Z = (a.ravel() for a in np.meshgrid(xs, zs))
    R, p = grasp.pose[:3, :3], grasp.pose[:3, 3]
    parts: set[int] = set()
    for side in (-1.0, 1.0):          # the finger at -y closes along +y, the other back
        y = side * (grasp.width / 2 + hand.clearance)
        origins = np.column_stack([X, np.full(len(X), y), Z]) @ R.T + p
        t, part = raycast(spec, origins, np.tile(-side * R[:, 1], (len(X), 1)),
                          world_from_object=world_from_object)
        hit = np.isfinite(t)
        if hit.any():
            parts |= set(part[hit & (t <= t[hit].min() + _PAD_TOUCH)].tolist())
    return parts


def select_low_side(spec: ObjectSpec, world_from_object: np.ndarray, grasps: list[Grasp],
                    n: int, hand: PandaHand | None = None) -> list[Grasp]:
    """Return the best ``n`` grasps (in order) whose two finger pads touch only the
    object's lowest-friction material (by ground truth).

    Both contact points must lie on it, and so must everything the pads touch
    (:func:`pad_parts`): a grasp with its contacts on a mug's glaze just above
    the rubber band and a fingertip on the band holds by the band.
    """
    if not grasps:
        return []
    low = float(np.min(spec.mu))
    contacts = np.concatenate([g.contacts for g in grasps])
    mu = true_friction(spec, contacts, world_from_object=world_from_object,
                       max_distance=0.01).reshape(-1, 2)
    on_low = np.all(np.abs(mu - low) < 1e-6, axis=1)
    low_parts = set(np.flatnonzero(np.abs(spec.mu - low) < 1e-6).tolist())
    chosen: list[Grasp] = []
    for g, ok in zip(grasps, on_low, strict=True):
        if len(chosen) == n:
            break
        if ok and pad_parts(spec, world_from_object, g, hand) <= low_parts:
            chosen.append(g)
    return chosen


def run_object(name: str, client, backend_factory, config: RunConfig, *,
               on_stage=None) -> ObjectRun:
    """Run one object through capture, stroke, estimate, mesh, plan and trials.

    Parameters
    ----------
    name : str
        Object of the library (or a path to an object file).
    client : GraspClient
        The service doing estimation, meshing and planning.
    backend_factory : callable
        ``backend_factory(name, seed) -> RobotBackend`` (a context manager).
    config : RunConfig
    on_stage : callable, optional
        ``on_stage(stage)`` is called as each stage starts (``capture``,
        ``stroke``, ``estimate``, ``mesh``, ``plan``, ``trials``), e.g. for a
        progress bar.
    """
    def report(stage: str) -> None:
        if on_stage is not None:
            on_stage(stage)

    spec = load_object(name)
    stages: dict[str, float] = {}
    with backend_factory(name, config.seed) as robot:
        T = robot.object_pose()
        report("capture")
        t = time.perf_counter()
        cloud = robot.capture(config.views)
        stages["capture"] = time.perf_counter() - t

        report("stroke")
        t = time.perf_counter()
        # the paper's protocol: a person places the stroke by hand across the materials
        # (from the object model) and presses into the face under it
        start, end = shifted_stroke(spec, T, config.seed)
        try:
            trace = robot.explore(start, end, normal_force=config.normal_force,
                                  press_direction=hand_press_direction(spec, start, end, T))
        except InputError:
            # the arm cannot make the moved stroke (reach, table): make the library's
            start, end = choose_stroke(spec, T)
            trace = robot.explore(start, end, normal_force=config.normal_force,
                                  press_direction=hand_press_direction(spec, start, end, T))
        stages["explore"] = time.perf_counter() - t

        report("estimate")
        t = time.perf_counter()
        est_reply = client.estimate(cloud.to_ply(), trace, seed=config.seed)
        estimated = EstimatedCloud.from_ply(est_reply.data)
        summary = est_reply.header.get("summary", {})
        stages["estimate"] = time.perf_counter() - t
        materials = summary.get("materials", [])
        score = score_estimate(spec, T, estimated, trace, materials_found=len(materials))
        run = ObjectRun(name=spec.name, seed=config.seed, spec=spec, world_from_object=T,
                        trace=trace, estimated=estimated, summary=summary, score=score,
                        stage_seconds=stages, top=config.top)
        if not config.grasps:
            return run

        report("mesh")
        t = time.perf_counter()
        mesh_reply = client.mesh(est_reply.data, **config.mesh_options)
        run.mesh = FrictionMesh.from_ply(mesh_reply.data)
        stages["mesh"] = time.perf_counter() - t

        report("plan")
        t = time.perf_counter()
        # the uniform guess is the highest friction the estimator found; with none found
        # there is no guess (never the true maximum): the uniform modes are not planned
        est_mus = [m["mu"] for m in materials if m.get("mu") is not None]
        run.uniform_mu = float(max(est_mus)) if est_mus else None
        modes = {"estimated": "estimated", "lcb": f"lcb:{config.lcb_k:g}"}
        if run.uniform_mu is not None:
            modes = {"uniform": f"uniform:{run.uniform_mu:.4f}", **modes}
        else:
            for key in ("uniform", "uniform_low_side"):
                run.plans[key] = []
                run.plan_summaries[key] = {"n_valid": None, "rejections": {},
                                           "not_planned": "no material was estimated, so "
                                                          "there is no uniform guess"}
        for key, mode in modes.items():
            top_k = _LOW_SIDE_POOL if key == "uniform" else config.top
            doc = client.plan(mesh_reply.data, friction=mode, n_samples=config.n_candidates,
                              top_k=top_k, seed=config.seed, max_tilt=config.max_tilt)
            grasps = grasps_from_dicts(doc)
            run.plan_summaries[key] = {"n_valid": doc.get("n_valid"),
                                       "rejections": doc.get("rejections", {})}
            if key == "uniform":
                run.plans["uniform_low_side"] = select_low_side(spec, T, grasps, config.top)
                grasps = grasps[:config.top]
            run.plans[key] = grasps
        stages["plan"] = time.perf_counter() - t

        t = time.perf_counter()
        jobs = [(mode, g) for mode in _MODES for g in run.plans.get(mode, [])]
        results = _run_trials(name, robot, jobs, config, report)
        for mode in _MODES:
            run.trials[mode] = [r for (m, _), r in zip(jobs, results, strict=True) if m == mode]
        stages["trials"] = time.perf_counter() - t
    return run


def _run_trials(name: str, robot, jobs: list[tuple[str, Grasp]], config: RunConfig,
                report) -> list[TrialResult]:
    """Execute ``jobs`` ((mode, grasp) pairs) from the settled world; return their results
    in order. With ``config.trial_processes == 2`` on a pybullet robot, the odd-numbered
    ones run meanwhile in a second world (:func:`_trial_batch`, a spawned process)."""
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    def here(batch):
        out = []
        for i, (mode, g) in batch:
            report(f"trial {i + 1}/{len(jobs)} ({mode})")
            robot.reset(config.seed)
            out.append(robot.execute(g, grasp_force=config.grasp_force))
        return out

    numbered = list(enumerate(jobs))
    if config.trial_processes < 2 or len(jobs) < 4 or not isinstance(robot, PybulletBackend):
        return here(numbered)
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    theirs = numbered[1::2]
    # spawn, not fork: this process holds zenoh and the service's threads
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        future = pool.submit(_trial_batch, name, config.seed, [g for _, (_, g) in theirs],
                             config.grasp_force, robot.trial_params)
        mine = here(numbered[0::2])
        other = future.result()
    results: list = [None] * len(jobs)
    for (i, _), r in zip(numbered[0::2], mine, strict=True):
        results[i] = r
    for (i, _), r in zip(theirs, other, strict=True):
        results[i] = r
    return results


def _trial_batch(name: str, seed: int, grasps: list[Grasp], grasp_force: float,
                 trial_params) -> list[TrialResult]:
    """Run ``grasps`` in a new pybullet world of ``name`` (seed ``seed``), each from the
    settled world, as :func:`run_object` does; in a worker process."""
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(name, seed=seed, trial_params=trial_params) as robot:
        out = []
        for g in grasps:
            robot.reset(seed)
            out.append(robot.execute(g, grasp_force=grasp_force))
    return out
