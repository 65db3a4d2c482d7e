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

from friction_model.checks import InputError
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.haptics import HapticTrace
from grasp_service.grasp import Grasp, grasps_from_dicts
from meshing.friction_mesh import FrictionMesh
from meshing.reconstruct import LEGACY_OPTIONS

from ..backend import DEFAULT_GRASP_FORCE, DEFAULT_NORMAL_FORCE, TrialResult
from ..objects.library import ObjectSpec, load_object, true_friction
from ..objects.strokes import check_stroke, choose_stroke, hand_press_direction
from .scoring import EstimationScore, score_estimate

__all__ = ["RunConfig", "ObjectRun", "run_object", "select_low_side", "shifted_stroke"]

# Repeat runs move the stroke sideways by up to this much (m), like a person
# placing the finger again.
_STROKE_JITTER = 0.004
# Candidates kept from the uniform plan to find the best grasps on the low-friction side.
_LOW_SIDE_POOL = 200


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
        Keywords of :func:`meshing.reconstruct` sent with the mesh request. The
        study keeps the first release's meshing (``LEGACY_OPTIONS``): the faster
        default meshing (FFT Poisson, decimated) has not matched its grasp
        outcomes on the case-study cups yet (benchmarks/bench_meshing_study.py).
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
    mesh_options: dict = field(default_factory=lambda: dict(LEGACY_OPTIONS))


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


def select_low_side(spec: ObjectSpec, world_from_object: np.ndarray, grasps: list[Grasp],
                    n: int) -> list[Grasp]:
    """Return the best ``n`` grasps (in order) whose two contacts both lie on the
    object's lowest-friction material (by ground truth)."""
    if not grasps:
        return []
    low = float(np.min(spec.mu))
    contacts = np.concatenate([g.contacts for g in grasps])
    mu = true_friction(spec, contacts, world_from_object=world_from_object,
                       max_distance=0.01).reshape(-1, 2)
    on_low = np.all(np.abs(mu - low) < 1e-6, axis=1)
    return [g for g, ok in zip(grasps, on_low, strict=True) if ok][:n]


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
        n_trials = sum(len(run.plans.get(m, [])) for m in ("uniform", "uniform_low_side",
                                                           "estimated", "lcb"))
        done = 0
        for mode in ("uniform", "uniform_low_side", "estimated", "lcb"):
            results = []
            for g in run.plans.get(mode, []):
                done += 1
                report(f"trial {done}/{n_trials} ({mode})")
                robot.reset(config.seed)
                results.append(robot.execute(g, grasp_force=config.grasp_force))
            run.trials[mode] = results
        stages["trials"] = time.perf_counter() - t
    return run
