"""Active haptic exploration on a robot: stroke, estimate, plan the next stroke, repeat.

Three loops over any :class:`RobotBackend` (pybullet or hardware), with the
estimation in-process (:func:`friction_model.estimate_friction`, refitted with
every stroke so far):

- :func:`active_estimate` strokes where :func:`friction_model.stroke_planning.plan_stroke`
  expects the uncertainty to fall most (on the top, or on a side face the robot
  can press), until the area-weighted predicted SD
  (:func:`friction_model.uncertainty.area_weighted_sd`) is below a threshold or
  the stroke budget is spent;
- :func:`random_strokes_estimate` is its baseline: random straight strokes
  (:func:`friction_model.stroke_planning.plan_random_stroke`), same budget;
- :func:`explore_to_grasp` meshes each estimate, plans with ``lcb:<k>`` and
  spends the next stroke near the best grasps' contacts while they lie where
  the variance is high; it stops when the top grasps' lower-bound quality
  stops rising.

By default each estimate is refined by where its samples lie
(:func:`friction_model.spatial.spatial_update`). The results are the frozen
dataclasses of :mod:`robot_bridge.exploration_results`.
"""

from __future__ import annotations

import time

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.face_strokes import StrokeProposal
from friction_model.haptics import concatenate_traces
from friction_model.params import ASSOCIATION, PLANNER, SIDE, PlannerParams, SideStrokeParams
from friction_model.pipeline import estimate_friction
from friction_model.pointcloud import PointCloud
from friction_model.spatial import spatial_update
from friction_model.stroke_geometry import SAMPLE_STEP
from friction_model.stroke_planning import plan_random_stroke, plan_stroke
from friction_model.uncertainty import area_weighted_sd, prior_cloud

from .backend import (
    DEFAULT_NORMAL_FORCE,
    MAX_PRESS_ALONG_PATH,
    RobotBackend,
    check_press_direction,
)
from .exploration_results import ActiveResult, ExploreToGraspResult, StopReason, StrokeStep

__all__ = ["active_estimate", "random_strokes_estimate", "explore_to_grasp",
           "proposal_press_direction", "MAX_BUDGET"]

#: Largest stroke budget one call accepts.
MAX_BUDGET = 32
# estimate_friction options that spatial_update shares (sample association)
_ASSOCIATION_OPTIONS = ("min_normal_force", "edge_radius", "force_ratio", "max_mu")


# ---------------------------------------------------------------------- helpers
def _check_budget(budget) -> int:
    if isinstance(budget, bool) or not isinstance(budget, int | np.integer) \
            or not 1 <= budget <= MAX_BUDGET:
        raise InputError(f"budget must be an integer in [1, {MAX_BUDGET}] strokes, got "
                         f"{budget!r}", field="budget", code="range")
    return int(budget)


def _check_threshold(value, name: str) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number or None, got {value!r}", field=name,
                         code="format") from None
    if not (np.isfinite(v) and v >= 0):
        raise InputError(f"{name} must be a finite number >= 0, got {value!r}", field=name,
                         code="range")
    return v


def _check_first(first_stroke):
    """Return ``(start, end, press_direction)`` of a given first stroke (``press`` None:
    straight down), or None."""
    if first_stroke is None:
        return None
    try:
        start, end, *rest = first_stroke
    except (TypeError, ValueError):
        rest = [None, None]
    if len(rest) > 1:
        raise InputError("first_stroke: expected (start (3,), end (3,)) in m, or (start, end, "
                         "press_direction (3,))", field="first_stroke", code="format")
    start = check_vector(start, "first_stroke", 3)
    end = check_vector(end, "first_stroke", 3)
    press = check_press_direction(rest[0] if rest else None, start, end)
    return start, end, press


def _line_points(start: np.ndarray, end: np.ndarray, step: float = SAMPLE_STEP) -> np.ndarray:
    k = max(int(np.linalg.norm(end - start) / step) + 1, 2)
    return start + np.linspace(0.0, 1.0, k)[:, None] * (end - start)


def _check_params(planner, side) -> tuple[PlannerParams, SideStrokeParams]:
    planner = PLANNER if planner is None else planner
    side = SIDE if side is None else side
    for name, value, kind in (("planner", planner, PlannerParams),
                              ("side", side, SideStrokeParams)):
        if not isinstance(value, kind):
            raise InputError(f"{name}: expected a {kind.__name__}, got {type(value).__name__}",
                             field=name, code="format")
    return planner, side


def proposal_press_direction(p: StrokeProposal) -> np.ndarray:
    """Return the (3,) unit direction the robot presses a proposal's stroke along: into
    its face (``-up``), or, where the path climbs the face's normal more steeply than
    the robot slides (:data:`robot_bridge.backend.MAX_PRESS_ALONG_PATH`; a frustum's
    slanted flank: 7 mm over 2.8 cm), square to the path in the plane of the path and
    ``up`` (the face under a climbing path leans the same way)."""
    press = -np.asarray(p.up, float)
    d = np.asarray(p.end, float) - np.asarray(p.start, float)
    length = float(np.linalg.norm(d))
    if length == 0 or abs(float(press @ d)) / length <= MAX_PRESS_ALONG_PATH:
        return press
    d /= length
    square = press - (press @ d) * d
    return square / np.linalg.norm(square)


class _Loop:
    """The shared machinery: capture, stroke with retries, estimate with all strokes."""

    def __init__(self, backend: RobotBackend, *, seed: int, cloud, views, normal_force,
                 estimate_options, planner, side, spatial, on_stage=None):
        if not isinstance(backend, RobotBackend):
            raise InputError(f"backend: expected a RobotBackend, got {type(backend).__name__}",
                             field="backend", code="format")
        self.backend = backend
        self.seed = int(seed)
        self.normal_force = float(normal_force)
        self.estimate_options = dict(estimate_options or {})
        self.planner, self.side = _check_params(planner, side)
        if not isinstance(spatial, bool | dict):
            raise InputError(f"spatial: expected True, False or a dict of spatial_update "
                             f"options, got {spatial!r}", field="spatial", code="format")
        self.spatial = None if spatial is False else ({} if spatial is True else dict(spatial))
        self.on_stage = on_stage
        self.steps: list[StrokeStep] = []
        if cloud is None:
            self.report("capture")
            cloud = backend.capture(views)
        elif not isinstance(cloud, PointCloud):
            raise InputError(f"cloud: expected a PointCloud, got {type(cloud).__name__}",
                             field="cloud", code="format")
        self.cloud = cloud
        self.failed: list[dict] = []
        self.no_stroke = False
        self._prior: EstimatedCloud | None = None

    def report(self, stage: str) -> None:
        """Tell ``on_stage`` what starts now (and how many strokes are done)."""
        if self.on_stage is not None:
            self.on_stage(stage, len(self.steps))

    @property
    def prior(self) -> EstimatedCloud:
        if self._prior is None:
            opts = {k: v for k, v in self.estimate_options.items()
                    if k in ("plane", "plane_distance", "max_distance", "origin", "outlier_k",
                             "outlier_std", "voxel_resolution", "seed_resolution")}
            self._prior = prior_cloud(self.cloud, seed=self.seed, **opts)
        return self._prior

    def touched(self) -> np.ndarray:
        parts = [s.trace.contact_xyz for s in self.steps]
        parts += [_line_points(np.asarray(f["start"]), np.asarray(f["end"]))
                  for f in self.failed]
        return np.concatenate(parts) if parts else np.zeros((0, 3))

    def refused(self) -> list:
        """The strokes the robot refused: (ends (2, 3), face normal or None) each."""
        return [(np.array([f["start"], f["end"]], float),
                 None if f.get("up") is None else np.asarray(f["up"], float))
                for f in self.failed if f.get("start") is not None]

    def strokes(self) -> np.ndarray:
        """(k, 2, 3) start and end of the strokes run so far."""
        return np.array([[s.start, s.end] for s in self.steps]).reshape(-1, 2, 3)

    def stroke(self, choose, first=None) -> bool:
        """Run one stroke (``first`` or ``choose(attempt)``), refit; False when none worked."""
        for attempt in range(self.side.retries + 1):
            if first is not None and attempt == 0:
                proposal, (start, end, press) = None, first
            else:
                self.report("choose the stroke" if attempt == 0 else
                            f"choose another stroke (try {attempt + 1})")
                t = time.perf_counter()
                try:
                    proposal = choose(attempt)
                except InputError as exc:
                    self.failed.append({"start": None, "end": None, "error": str(exc)})
                    self.no_stroke = True
                    return False
                t_prop = time.perf_counter() - t
                # the finger presses into the face the planner found in the cloud
                start, end, press = proposal.start, proposal.end, \
                    proposal_press_direction(proposal)
            self.report("stroke")
            t = time.perf_counter()
            try:
                trace = self.backend.explore(start, end, normal_force=self.normal_force,
                                             press_direction=press)
            except InputError as exc:
                self.failed.append({"start": [float(x) for x in start],
                                    "end": [float(x) for x in end], "error": str(exc),
                                    "up": None if proposal is None
                                    else [float(x) for x in proposal.up]})
                continue
            t_exp = time.perf_counter() - t
            self.estimate(start, end, proposal, trace,
                          {"explore": t_exp, **({"propose": t_prop} if proposal else {})})
            return True
        self.no_stroke = False
        return False

    def estimate(self, start, end, proposal, trace, seconds) -> None:
        self.report("estimate")
        t = time.perf_counter()
        traces = [s.trace for s in self.steps] + [trace]
        trace_all = concatenate_traces(traces)
        est, summary = estimate_friction(self.cloud, trace_all, seed=self.seed,
                                         **self.estimate_options)
        if self.spatial is not None:
            assoc = {k: v for k, v in self.estimate_options.items()
                     if k in _ASSOCIATION_OPTIONS}
            assoc["max_distance"] = self.estimate_options.get("max_association_distance",
                                                              ASSOCIATION.max_distance)
            est = spatial_update(est, trace_all, **{**assoc, **self.spatial})
        seconds["estimate"] = time.perf_counter() - t
        summary = dict(summary)
        summary["n_strokes"] = len(traces)
        summary["spatial"] = self.spatial is not None
        self.steps.append(StrokeStep(np.asarray(start, float), np.asarray(end, float), proposal,
                                     trace, est, summary, area_weighted_sd(est), seconds))

    def fail_reason(self) -> StopReason:
        return StopReason.NO_STROKE if self.no_stroke else StopReason.EXPLORE_FAILED


# ---------------------------------------------------------------------- loops
def active_estimate(backend: RobotBackend, *, budget: int = 4, sd_threshold: float | None = 0.05,
                    seed: int = 0, first_stroke=None, cloud: PointCloud | None = None,
                    views: int = 3, normal_force: float = DEFAULT_NORMAL_FORCE,
                    estimate_options: dict | None = None,
                    planner: PlannerParams | None = None, side: SideStrokeParams | None = None,
                    spatial: bool | dict = True, on_stage=None) -> ActiveResult:
    """Return the strokes and estimates of active exploration on ``backend``'s object.

    Captures the scene (unless ``cloud`` is given), then repeats: stroke,
    estimate with every stroke so far, stop when the area-weighted predicted SD
    is below ``sd_threshold`` or ``budget`` strokes are spent, else plan
    the next stroke (:func:`friction_model.stroke_planning.plan_stroke`, avoiding
    every point touched so far, turned away from earlier strokes while no edge
    within one colour is known). A stroke the robot refuses (InputError from
    ``explore``) is marked touched and the next-best proposal is tried, up to
    ``side.retries`` times, with no end within ``planner.avoid_radius`` (on a
    side face ``side.side_avoid``) of the ends of a stroke refused on that face.
    An object with no top surface a stroke fits on gets strokes on its vertical
    faces that look towards the robot (above ``side.min_side_height``), unless
    ``planner.up`` is set.

    Parameters
    ----------
    backend : RobotBackend
    budget : int
        Most strokes run, in [1, :data:`MAX_BUDGET`].
    sd_threshold : float or None
        Stop once :func:`friction_model.uncertainty.area_weighted_sd` falls below it; None
        spends the whole budget.
    seed : int
        Seeds estimation and the stroke proposals (stroke i uses ``seed + i``).
    first_stroke : (start (3,), end (3,)) or (start, end, press_direction (3,)), optional
        The first path (e.g. :func:`robot_bridge.choose_stroke`'s), pressed
        straight down unless a press direction is given; by default it is
        planned from the cloud's geometry alone
        (:func:`friction_model.uncertainty.prior_cloud`). Planned
        strokes press along ``-proposal.up``, the face normal found in the cloud.
    cloud : PointCloud, optional
        A scene already captured (saves the capture).
    views : int
        Viewpoints of the capture.
    normal_force : float
        N, pressed on every stroke.
    estimate_options : dict, optional
        Keyword arguments of :func:`friction_model.estimate_friction`.
    planner : PlannerParams, optional
        The stroke planner's settings (``length``, ``reach``, ``n_candidates``,
        ``finger_radius``, ...; default :data:`friction_model.params.PLANNER`).
    side : SideStrokeParams, optional
        Side-face strokes and retries (default :data:`friction_model.params.SIDE`).
    spatial : bool or dict
        Refine each estimate with :func:`friction_model.spatial.spatial_update`
        (a dict gives its options; False keeps the colour-only estimate). The
        colour model alone cannot tell two materials of one colour apart, nor
        know that surface far from every stroke may differ (cork trivet).
    on_stage : callable, optional
        ``on_stage(stage, strokes_done)`` is called as each stage starts
        (``capture``, ``choose the stroke``, ``stroke``, ``estimate``), e.g. to
        drive a progress bar (:class:`robot_bridge.progress.StageProgress`).

    Returns
    -------
    ActiveResult

    Raises
    ------
    InputError
        Bad parameters, or the first stroke failed and no other could be run.
    """
    budget = _check_budget(budget)
    sd_threshold = _check_threshold(sd_threshold, "sd_threshold")
    first = _check_first(first_stroke)
    loop = _Loop(backend, seed=seed, cloud=cloud, views=views, normal_force=normal_force,
                 estimate_options=estimate_options, planner=planner, side=side,
                 spatial=spatial, on_stage=on_stage)

    def choose(attempt: int) -> StrokeProposal:
        i = len(loop.steps)
        base = loop.steps[-1].estimated if loop.steps else loop.prior
        return plan_stroke(base, loop.planner, touched_xyz=loop.touched(),
                           strokes=loop.strokes(), refused=loop.refused(),
                           seed=seed + i + 97 * attempt, side=loop.side)

    return _run_estimate(loop, choose, first, budget, sd_threshold, "active")


def random_strokes_estimate(backend: RobotBackend, *, budget: int = 4,
                            sd_threshold: float | None = None, seed: int = 0,
                            cloud: PointCloud | None = None, views: int = 3,
                            normal_force: float = DEFAULT_NORMAL_FORCE,
                            estimate_options: dict | None = None,
                            planner: PlannerParams | None = None,
                            side: SideStrokeParams | None = None,
                            spatial: bool | dict = True, on_stage=None) -> ActiveResult:
    """Return the strokes and estimates of random straight strokes (the baseline).

    As :func:`active_estimate`, but every stroke is
    :func:`friction_model.stroke_planning.plan_random_stroke` on the captured
    cloud (seeded by ``seed``; of ``planner`` it uses ``length``, ``reach``,
    ``finger_radius``, ``margin``, ``up``, ``top_angle``, ``voxel_size``). By
    default the whole budget is spent.
    """
    budget = _check_budget(budget)
    sd_threshold = _check_threshold(sd_threshold, "sd_threshold")
    loop = _Loop(backend, seed=seed, cloud=cloud, views=views, normal_force=normal_force,
                 estimate_options=estimate_options, planner=planner, side=side,
                 spatial=spatial, on_stage=on_stage)
    draws = iter(range(10 ** 6))

    def choose(attempt: int) -> StrokeProposal:
        return plan_random_stroke(loop.prior, loop.planner,
                                  seed=seed * 100_003 + next(draws), side=loop.side)

    return _run_estimate(loop, choose, None, budget, sd_threshold, "random")


def _advance(loop: _Loop, choose, first) -> bool:
    """Make the next stroke; return False when none could be made after the first.

    Raises InputError when not even the first stroke could be made.
    """
    if loop.stroke(choose, first if not loop.steps else None):
        return True
    if not loop.steps:
        msgs = "; ".join(f["error"] for f in loop.failed)
        raise InputError(f"no stroke could be run on the object: {msgs}",
                         field="first_stroke", code="range")
    return False


def _run_estimate(loop: _Loop, choose, first, budget, sd_threshold, method) -> ActiveResult:
    reason = StopReason.BUDGET
    while len(loop.steps) < budget:
        if not _advance(loop, choose, first):
            reason = loop.fail_reason()
            break
        if sd_threshold is not None and loop.steps[-1].area_weighted_sd < sd_threshold:
            reason = StopReason.THRESHOLD
            break
    return ActiveResult(steps=tuple(loop.steps), stop_reason=reason, cloud=loop.cloud,
                        failed=tuple(loop.failed), method=method)


def explore_to_grasp(backend: RobotBackend, *, budget: int = 4, k: float = 2.0, top: int = 5,
                     n_samples: int = 1000, seed: int = 0, first_stroke=None,
                     cloud: PointCloud | None = None, views: int = 3,
                     normal_force: float = DEFAULT_NORMAL_FORCE, min_gain: float = 0.05,
                     contact_sd_threshold: float = 0.05,
                     estimate_options: dict | None = None,
                     planner: PlannerParams | None = None, side: SideStrokeParams | None = None,
                     mesh_options: dict | None = None, plan_options: dict | None = None,
                     spatial: bool | dict = True, on_stage=None) -> ExploreToGraspResult:
    """Return strokes and grasps of the explore-to-grasp loop on ``backend``'s object.

    After each stroke: estimate with all strokes, mesh
    (:func:`meshing.reconstruct`), plan with ``lcb:<k>``
    (:func:`grasp_service.planner.plan`). Stop when the budget is spent, when
    the top grasps' mean lower-bound quality rose by less than ``min_gain``
    (relative) over the previous stroke's, or when every contact of the top
    grasps has a predicted SD at most ``contact_sd_threshold``. Otherwise the
    next stroke is planned with the uncertain contacts as focus (``focus_xyz`` of
    :func:`friction_model.stroke_planning.plan_stroke`, weighted by
    ``planner.focus_weight`` within ``planner.focus_radius``).

    Parameters
    ----------
    budget, seed, first_stroke, cloud, views, normal_force, estimate_options, planner, \
side, spatial, on_stage
        As :func:`active_estimate` (``on_stage`` also hears ``mesh and plan``).
    k : float
        The ``lcb:<k>`` mode: plan with ``mu - k sd`` at each contact.
    top : int
        Grasps kept per plan (and whose contacts steer the next stroke).
    n_samples : int
        Candidates sampled per plan.
    min_gain : float
        Relative rise of the top grasps' quality below which the loop stops.
    contact_sd_threshold : float
        Contacts with a larger predicted SD count as uncertain.
    mesh_options, plan_options : dict, optional
        Keyword arguments of :func:`meshing.reconstruct` and
        :func:`grasp_service.planner.plan`.

    Returns
    -------
    ExploreToGraspResult
    """
    from grasp_service.planner import plan
    from meshing import reconstruct

    budget = _check_budget(budget)
    for name, v in (("k", k), ("min_gain", min_gain),
                    ("contact_sd_threshold", contact_sd_threshold)):
        _check_threshold(v, name)
    if isinstance(top, bool) or not isinstance(top, int | np.integer) or not 1 <= top <= 100:
        raise InputError(f"top must be an integer in [1, 100], got {top!r}", field="top",
                         code="range")
    first = _check_first(first_stroke)
    mode = f"lcb:{float(k):g}"
    loop = _Loop(backend, seed=seed, cloud=cloud, views=views, normal_force=normal_force,
                 estimate_options=estimate_options, planner=planner, side=side,
                 spatial=spatial, on_stage=on_stage)
    mesh_options = dict(mesh_options or {})
    plan_options = dict(plan_options or {})
    best_q: list[float] = []
    top_q: list[float] = []
    contact_sd: list[float] = []
    focus: list[np.ndarray | None] = [None]
    grasps: tuple = ()
    fmesh = None

    def choose(attempt: int) -> StrokeProposal:
        i = len(loop.steps)
        near = focus[0] if focus[0] is not None and len(focus[0]) else None
        return plan_stroke(loop.steps[-1].estimated if loop.steps else loop.prior,
                           loop.planner, touched_xyz=loop.touched(), strokes=loop.strokes(),
                           focus_xyz=near, refused=loop.refused(),
                           seed=seed + i + 97 * attempt, side=loop.side)

    reason = StopReason.BUDGET
    while len(loop.steps) < budget:
        if not _advance(loop, choose, first):
            reason = loop.fail_reason()
            break
        est = loop.steps[-1].estimated
        if on_stage is not None:  # reported as part of the stroke just made
            on_stage("mesh and plan", len(loop.steps) - 1)
        t = time.perf_counter()
        fmesh = reconstruct(est, seed=seed, **mesh_options)
        result = plan(fmesh, friction=mode, n_samples=n_samples, top_k=top, seed=seed,
                      **plan_options)
        loop.steps[-1].seconds["mesh_plan"] = time.perf_counter() - t
        grasps = tuple(result.grasps)
        q = np.array([g.quality for g in grasps], float)
        best_q.append(float(q.max()) if len(q) else 0.0)
        top_q.append(float(q.mean()) if len(q) else 0.0)
        if grasps:
            contacts = np.concatenate([g.contacts for g in grasps])
            sd = np.sqrt(np.concatenate([g.contact_mu_var for g in grasps]))
            contact_sd.append(float(sd.max()))
            focus[0] = contacts[sd > contact_sd_threshold]
        else:
            contact_sd.append(float("nan"))
            focus[0] = None
        if len(top_q) >= 2 and top_q[-2] > 0 and top_q[-1] < top_q[-2] * (1.0 + min_gain):
            reason = StopReason.CONVERGED
            break
        if grasps and contact_sd[-1] <= contact_sd_threshold:
            reason = StopReason.CONTACTS_KNOWN
            break
    return ExploreToGraspResult(steps=tuple(loop.steps), best_quality=tuple(best_q),
                                top_quality=tuple(top_q), contact_sd=tuple(contact_sd),
                                grasps=grasps, stop_reason=reason, mesh=fmesh,
                                friction_mode=mode, failed=tuple(loop.failed))

