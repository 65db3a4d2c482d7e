"""Active haptic exploration on a robot: stroke, estimate, plan the next stroke, repeat.

Three loops over any :class:`RobotBackend` (pybullet or hardware), with the
estimation in-process (:func:`friction_model.estimate_friction`, refitted with
every stroke so far):

- :func:`active_estimate` strokes where :func:`friction_model.propose_stroke`
  expects the uncertainty to fall most, until the area-weighted predicted SD
  (:func:`friction_model.area_weighted_sd`) is below a threshold or the stroke
  budget is spent;
- :func:`random_strokes_estimate` is its baseline: random straight strokes on
  the top surface, same budget;
- :func:`explore_to_grasp` meshes each estimate, plans with ``lcb:<k>`` and
  spends the next stroke near the best grasps' contacts while they lie where
  the variance is high; it stops when the top grasps' lower-bound quality
  stops rising.

By default each estimate is refined by where its samples lie
(:func:`friction_model.spatial.spatial_update`). The results are frozen
dataclasses with JSON-ready ``to_dict()``.
"""

from __future__ import annotations

import enum
import time
from dataclasses import dataclass, field, replace

import numpy as np

from fgrasp_core.checks import InputError, check_vector
from friction_model.active import (
    DEFAULT_STROKE_LENGTH,
    StrokeProposal,
    area_weighted_sd,
    concatenate_traces,
    prior_cloud,
    propose_stroke,
    random_stroke,
)
from friction_model.color_classes import color_classes
from friction_model.estimated_cloud import EstimatedCloud
from friction_model.haptics import HapticTrace
from friction_model.params import ASSOCIATION, SIDE
from friction_model.pipeline import estimate_friction
from friction_model.pointcloud import PointCloud
from friction_model.spatial import spatial_update

from .backend import (
    DEFAULT_NORMAL_FORCE,
    MAX_PRESS_ALONG_PATH,
    RobotBackend,
    check_press_direction,
)
from .objects.strokes import MIN_SIDE_HEIGHT

__all__ = ["StopReason", "StrokeStep", "ActiveResult", "ExploreToGraspResult",
           "active_estimate", "random_strokes_estimate", "explore_to_grasp",
           "MAX_BUDGET"]

#: Largest stroke budget one call accepts.
MAX_BUDGET = 32
# estimate_friction options that spatial_update shares (sample association)
_ASSOCIATION_OPTIONS = ("min_normal_force", "edge_radius", "force_ratio", "max_mu")
# Side strokes and short strokes: the values and their reasons are friction_model.params.SIDE
_SIDE_ANGLE = SIDE.side_angle
# the lowest side stroke the hand presses level (robot_bridge.objects.LEVEL_HAND_HEIGHT)
_LEVEL_HAND_HEIGHT = SIDE.level_hand_height
_SIDE_AVOID = SIDE.side_avoid
_SIDE_MARGIN = SIDE.side_margin
_SIDE_MIN_LENGTH = SIDE.side_min_length
_SIDE_OFFSET = SIDE.side_offset
_SHORT_LENGTH = SIDE.short_length
_SHORTEST_LENGTH = SIDE.shortest_length
_SHORTEST_MARGIN = SIDE.shortest_margin
_SIDE_SCORE_RATIO = SIDE.side_score_ratio
_WIDE_TURNS = SIDE.wide_turns
_WIDE_SIDE_ANGLE = SIDE.wide_side_angle
_SIDE_TURN = SIDE.side_turn
_SAME_FACE = SIDE.same_face
_RETRIES = SIDE.retries


class StopReason(enum.Enum):
    """Why a loop stopped."""

    THRESHOLD = "threshold"            # area-weighted SD below the threshold
    BUDGET = "budget"                  # every stroke of the budget spent
    NO_STROKE = "no_stroke"            # no valid stroke left on the top surface
    EXPLORE_FAILED = "explore_failed"  # the robot refused every proposed stroke
    CONVERGED = "converged"            # lower-bound grasp quality stopped rising
    CONTACTS_KNOWN = "contacts_known"  # the best grasps' contacts are already certain


@dataclass(frozen=True, eq=False)
class StrokeStep:
    """One stroke and the estimate made with it and every stroke before it.

    Attributes
    ----------
    start, end : (3,) float64
        The path run, base frame, m.
    proposal : StrokeProposal or None
        What the planner expected (None for a stroke given by the caller).
    trace : HapticTrace
        This stroke's samples.
    estimated : EstimatedCloud
        Estimate from all strokes up to this one.
    summary : dict
        :func:`friction_model.estimate_friction`'s JSON-ready summary.
    area_weighted_sd : float
        Of ``estimated``.
    seconds : dict
        Wall time of ``explore``, ``estimate`` and ``propose`` (of the next stroke).
    """

    start: np.ndarray
    end: np.ndarray
    proposal: StrokeProposal | None
    trace: HapticTrace
    estimated: EstimatedCloud
    summary: dict
    area_weighted_sd: float
    seconds: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the JSON-ready form (the trace and cloud stay out: they go to files)."""
        return {"start": [float(x) for x in self.start], "end": [float(x) for x in self.end],
                "proposal": None if self.proposal is None else self.proposal.to_dict(),
                "n_samples": len(self.trace), "summary": self.summary,
                "area_weighted_sd": float(self.area_weighted_sd),
                "seconds": {k: float(v) for k, v in self.seconds.items()}}


@dataclass(frozen=True, eq=False)
class ActiveResult:
    """The strokes of an exploration loop and the estimate after each.

    Attributes
    ----------
    steps : tuple of StrokeStep
    stop_reason : StopReason
    cloud : PointCloud
        The captured scene every estimate was made from.
    failed : tuple of dict
        Strokes the robot refused: ``start``, ``end``, ``error``, ``up`` (the face normal).
    method : str
        ``"active"`` or ``"random"``.
    """

    steps: tuple
    stop_reason: StopReason
    cloud: PointCloud
    failed: tuple = ()
    method: str = "active"

    @property
    def estimated(self) -> EstimatedCloud:
        """The last estimate (all strokes)."""
        return self.steps[-1].estimated

    @property
    def trace(self) -> HapticTrace:
        """All strokes as one trace."""
        return concatenate_traces([s.trace for s in self.steps])

    @property
    def area_weighted_sds(self) -> list[float]:
        """Area-weighted SD after each stroke."""
        return [s.area_weighted_sd for s in self.steps]

    def to_dict(self) -> dict:
        """Return the JSON-ready form."""
        return {"method": self.method, "n_strokes": len(self.steps),
                "stop_reason": self.stop_reason.value,
                "area_weighted_sd": self.area_weighted_sds,
                "strokes": [s.to_dict() for s in self.steps],
                "failed": [dict(f) for f in self.failed]}


@dataclass(frozen=True, eq=False)
class ExploreToGraspResult:
    """Explore-to-grasp: strokes, the lower-bound quality after each, the final grasps.

    Attributes
    ----------
    steps : tuple of StrokeStep
    best_quality : tuple of float
        Best ``lcb:<k>`` grasp quality after each stroke (0 when none found).
    top_quality : tuple of float
        Mean quality of the top grasps after each stroke.
    contact_sd : tuple of float
        Largest predicted friction SD at the top grasps' contacts after each stroke.
    grasps : tuple of Grasp
        The final plan (best first).
    stop_reason : StopReason
    mesh : FrictionMesh
        The final mesh.
    friction_mode : str
    failed : tuple of dict
    """

    steps: tuple
    best_quality: tuple
    top_quality: tuple
    contact_sd: tuple
    grasps: tuple
    stop_reason: StopReason
    mesh: object
    friction_mode: str
    failed: tuple = ()

    @property
    def estimated(self) -> EstimatedCloud:
        """The last estimate (all strokes)."""
        return self.steps[-1].estimated

    def to_dict(self) -> dict:
        """Return the JSON-ready form (grasps as :meth:`Grasp.to_dict`)."""
        return {"n_strokes": len(self.steps), "stop_reason": self.stop_reason.value,
                "friction_mode": self.friction_mode,
                "best_quality": [float(q) for q in self.best_quality],
                "top_quality": [float(q) for q in self.top_quality],
                "contact_sd": [float(s) for s in self.contact_sd],
                "area_weighted_sd": [s.area_weighted_sd for s in self.steps],
                "strokes": [s.to_dict() for s in self.steps],
                "grasps": [g.to_dict() for g in self.grasps],
                "failed": [dict(f) for f in self.failed]}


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


def _line_points(start: np.ndarray, end: np.ndarray, step: float = 0.0025) -> np.ndarray:
    k = max(int(np.linalg.norm(end - start) / step) + 1, 2)
    return start + np.linspace(0.0, 1.0, k)[:, None] * (end - start)


def _side_ups(xyz: np.ndarray, turns=None) -> list[np.ndarray]:
    """Return the outward normals of the vertical faces a finger can press from the
    robot's side (base at the origin): horizontal, facing the base and turned
    :data:`_SIDE_TURN` deg either way, or ``turns`` (deg) from facing it. (Further
    round a curved side the finger presses it obliquely: its samples on a glazed mug
    read 0.14 for 0.10 and the association drops them.)"""
    centre = xyz.mean(axis=0)
    radial = np.array([centre[0], centre[1], 0.0])
    norm = float(np.linalg.norm(radial))
    radial = radial / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
    base = np.arctan2(-radial[1], -radial[0])
    turns = [0.0, -_SIDE_TURN, _SIDE_TURN] if turns is None else turns
    return [np.array([np.cos(t), np.sin(t), 0.0]) for t in base + np.radians(turns)]


def _avoid(refused, up, radius: float | None = None) -> dict:
    """Return ``{"avoid_xyz": ...}``: the ends of the refused strokes ``refused`` (list
    of (ends (2, 3), up or None)) made on the face whose normal is ``up`` (and
    ``avoid_radius`` when given), or {} without ``refused``."""
    if refused is None:
        return {}
    u = np.asarray(up, float)
    ends = [e for e, f_up in refused if f_up is None or float(np.dot(f_up, u)) > _SAME_FACE]
    out = {"avoid_xyz": np.concatenate(ends) if ends else np.zeros((0, 3))}
    return out if radius is None else {**out, "avoid_radius": radius}


def _on_faces(fn, base: EstimatedCloud, refused=None, **kw) -> StrokeProposal:
    """Return ``fn(base, **kw)`` on the top surface, or, when the object has no top a
    stroke fits on (a cup, a standing knife), the best on a side face the robot can
    press, at least :data:`MIN_SIDE_HEIGHT` above the table, or failing both a short
    top stroke (curved objects: a bent tube, a scanned animal). After the first stroke
    (``kw["strokes"]`` not empty) the best side proposal replaces the top's when its
    score (the area-weighted variance it removes) is more than
    ``SIDE.side_score_ratio`` times the top's: a band round the side that no stroke
    touched beats a top already stroked. ``refused`` (see
    :func:`_avoid`) keeps each face's proposals off the ends of strokes the robot
    refused on that face.

    On a side face a stroke above
    :data:`robot_bridge.objects.strokes.LEVEL_HAND_HEIGHT` (pressed with the hand
    level, the flat of the fingertip on the face) is preferred to one reaching lower
    (the hand pitched, its rim on the face) unless the lower one runs over more colour
    classes (:func:`_side_key`): on the library mug a 2-10 cm stroke over glaze, band
    and glaze read the upper glaze 15 % low and scored 0.035 against 0.024 for the
    5.7-10 cm one over the same colours."""
    if "up" in kw:
        return fn(base, **{**kw, **_avoid(refused, kw["up"])})
    top_p, first = None, None
    try:
        top_p = fn(base, **{**kw, **_avoid(refused, (0.0, 0.0, 1.0))})
    except InputError as exc:
        first = exc
    # after the first stroke the side faces compete with the top on the variance a stroke
    # removes: a top of one colour already stroked teaches nothing, a band round the side
    # may be the material no stroke has touched
    strokes = kw.get("strokes")
    compare = (top_p is not None and fn is propose_stroke and np.isfinite(_SIDE_SCORE_RATIO)
               and strokes is not None and len(strokes) > 0)
    if top_p is not None and not compare:
        return top_p
    lo, hi = kw.get("length", DEFAULT_STROKE_LENGTH)
    colours = None
    best, best_key = None, None
    # the faces looking at the base first, pressed square; failing them (a small curved
    # object: a duck, a lying bent tube) the faces further round, with a wider band of
    # normals (the robot follows a face up to MAX_PRESS_TILT from the press)
    top = float(base.cloud.xyz[:, 2].max())
    facing = (0.0, -_SIDE_TURN, _SIDE_TURN)
    for turns, angle in ((facing, _SIDE_ANGLE), (_WIDE_TURNS, _SIDE_ANGLE),
                         (facing + tuple(_WIDE_TURNS), _WIDE_SIDE_ANGLE)):
        if best is not None:
            break
        for floor in (_LEVEL_HAND_HEIGHT, MIN_SIDE_HEIGHT):
            if top < floor + _SIDE_MIN_LENGTH:
                continue  # no side stroke fits above this floor
            box = np.array([[-1e3, -1e3, floor], [1e3, 1e3, 1e3]])
            if kw.get("reach") is not None:
                user = np.asarray(kw["reach"], float)
                box = np.stack([np.maximum(box[0], user[0]), np.minimum(box[1], user[1])])
            for up in _side_ups(base.cloud.xyz, turns):
                try:
                    p = fn(base, **{**kw, **_avoid(refused, up, _SIDE_AVOID), "up": up,
                                    "reach": box,
                                    "top_angle": min(kw.get("top_angle", angle), angle),
                                    "margin": max(kw.get("margin", _SIDE_MARGIN), _SIDE_MARGIN),
                                    "length": (min(lo, _SIDE_MIN_LENGTH),
                                               max(hi, _SIDE_MIN_LENGTH))})
                except InputError:
                    continue
                if fn is random_stroke:
                    key = (floor >= _LEVEL_HAND_HEIGHT, 0.0)
                else:
                    if colours is None:
                        colours = _region_colours(base, kw.get("color_tolerance"))
                    key = _side_key(p, colours, floor >= _LEVEL_HAND_HEIGHT)
                if best is None or key > best_key:
                    # ends just outside the measured face: on a thin wall (a cup) depth
                    # noise can put a point nearer the inner surface than the outer one
                    best, best_key = replace(p, start=p.start + _SIDE_OFFSET * up,
                                             end=p.end + _SIDE_OFFSET * up), key
            if best is not None and fn is random_stroke:
                break  # the baseline draws where it can, level first; no colour preference
    if top_p is not None:
        return best if best is not None and best.score > _SIDE_SCORE_RATIO * top_p.score \
            else top_p
    if best is None and lo > _SHORT_LENGTH:
        # a curved object with neither a flat top nor a flat side (a bent tube lying, a
        # duck): a short stroke along the top still fits where a 4 cm chord leaves it,
        # and failing that a 2 cm one with 5 mm margins
        for short, margin in ((_SHORT_LENGTH, None), (_SHORTEST_LENGTH, _SHORTEST_MARGIN)):
            try:
                return fn(base, **{**kw, **_avoid(refused, (0.0, 0.0, 1.0)),
                                   "length": (short, max(hi, short)),
                                   **({} if margin is None else {"margin": margin})})
            except InputError:
                pass
    if best is None:
        raise first
    return best


def _press_of(p: StrokeProposal) -> np.ndarray:
    """Return the press direction of a proposal: into its face (``-up``), or, where the
    path climbs the face's normal more steeply than the robot slides (a frustum's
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


def _region_colours(base: EstimatedCloud, color_tolerance=None) -> dict:
    """Return ``{region label: colour class}`` of the cloud's regions."""
    labels = np.unique(base.region)
    opts = {} if color_tolerance is None else {"chroma_tolerance": color_tolerance}
    return dict(zip(labels.tolist(),
                    color_classes(base.cloud.rgb, base.region, **opts).tolist(), strict=True))


def _side_key(p: StrokeProposal, colours: dict, level: bool) -> tuple:
    """Return the preference of a side proposal: colour classes it runs over, then a
    level hand, then its score."""
    return (len({colours.get(int(r)) for r in p.regions}), level, p.score)


class _Loop:
    """The shared machinery: capture, stroke with retries, estimate with all strokes."""

    def __init__(self, backend: RobotBackend, *, seed: int, cloud, views, normal_force,
                 estimate_options, propose_options, spatial, on_stage=None):
        if not isinstance(backend, RobotBackend):
            raise InputError(f"backend: expected a RobotBackend, got {type(backend).__name__}",
                             field="backend", code="format")
        self.backend = backend
        self.seed = int(seed)
        self.normal_force = float(normal_force)
        self.estimate_options = dict(estimate_options or {})
        self.propose_options = dict(propose_options or {})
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
        for attempt in range(_RETRIES + 1):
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
                start, end, press = proposal.start, proposal.end, _press_of(proposal)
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
                    propose_options: dict | None = None,
                    spatial: bool | dict = True, on_stage=None) -> ActiveResult:
    """Return the strokes and estimates of active exploration on ``backend``'s object.

    Captures the scene (unless ``cloud`` is given), then repeats: stroke,
    estimate with every stroke so far, stop when the area-weighted predicted SD
    is below ``sd_threshold`` or ``budget`` strokes are spent, else propose
    the next stroke (:func:`friction_model.propose_stroke`, avoiding every
    point touched so far, turned away from earlier strokes while no edge
    within one colour is known). A stroke the robot refuses (InputError from
    ``explore``) is marked touched and the next-best proposal is tried, with
    no end within 3 cm of a refused stroke's ends. An
    object with no top surface a stroke fits on gets strokes on its vertical
    faces that look towards the robot (above :data:`MIN_SIDE_HEIGHT`), unless
    ``propose_options`` sets ``up``.

    Parameters
    ----------
    backend : RobotBackend
    budget : int
        Most strokes run, in [1, :data:`MAX_BUDGET`].
    sd_threshold : float or None
        Stop once :func:`friction_model.area_weighted_sd` falls below it; None
        spends the whole budget.
    seed : int
        Seeds estimation and the stroke proposals (stroke i uses ``seed + i``).
    first_stroke : (start (3,), end (3,)) or (start, end, press_direction (3,)), optional
        The first path (e.g. :func:`robot_bridge.choose_stroke`'s), pressed
        straight down unless a press direction is given; by default it is
        proposed from the cloud's geometry alone (:func:`prior_cloud`). Proposed
        strokes press along ``-proposal.up``, the face normal found in the cloud.
    cloud : PointCloud, optional
        A scene already captured (saves the capture).
    views : int
        Viewpoints of the capture.
    normal_force : float
        N, pressed on every stroke.
    estimate_options : dict, optional
        Keyword arguments of :func:`friction_model.estimate_friction`.
    propose_options : dict, optional
        Keyword arguments of :func:`friction_model.propose_stroke` (``length``,
        ``reach``, ``n_candidates``, ``finger_radius``, ...).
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
                 estimate_options=estimate_options, propose_options=propose_options,
                 spatial=spatial, on_stage=on_stage)

    def choose(attempt: int) -> StrokeProposal:
        i = len(loop.steps)
        base = loop.steps[-1].estimated if loop.steps else loop.prior
        return _on_faces(propose_stroke, base, touched_xyz=loop.touched(),
                         strokes=loop.strokes(), refused=loop.refused(),
                         seed=seed + i + 97 * attempt, **loop.propose_options)

    return _run_estimate(loop, choose, first, budget, sd_threshold, "active")


def random_strokes_estimate(backend: RobotBackend, *, budget: int = 4,
                            sd_threshold: float | None = None, seed: int = 0,
                            cloud: PointCloud | None = None, views: int = 3,
                            normal_force: float = DEFAULT_NORMAL_FORCE,
                            estimate_options: dict | None = None,
                            propose_options: dict | None = None,
                            spatial: bool | dict = True, on_stage=None) -> ActiveResult:
    """Return the strokes and estimates of random straight strokes (the baseline).

    As :func:`active_estimate`, but every stroke is
    :func:`friction_model.random_stroke` on the top surface of the captured
    cloud (seeded by ``seed``; ``propose_options`` may set ``length``,
    ``reach``, ``finger_radius``, ``margin``, ``up``, ``top_angle``). By
    default the whole budget is spent.
    """
    budget = _check_budget(budget)
    sd_threshold = _check_threshold(sd_threshold, "sd_threshold")
    loop = _Loop(backend, seed=seed, cloud=cloud, views=views, normal_force=normal_force,
                 estimate_options=estimate_options, propose_options=propose_options,
                 spatial=spatial, on_stage=on_stage)
    keep = {k: v for k, v in loop.propose_options.items()
            if k in ("length", "reach", "finger_radius", "margin", "up", "top_angle",
                     "voxel_size")}
    draws = iter(range(10 ** 6))

    def choose(attempt: int) -> StrokeProposal:
        return _on_faces(random_stroke, loop.prior, seed=seed * 100_003 + next(draws), **keep)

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
                     contact_sd_threshold: float = 0.05, focus_weight: float = 4.0,
                     focus_radius: float = 0.03, estimate_options: dict | None = None,
                     propose_options: dict | None = None, mesh_options: dict | None = None,
                     plan_options: dict | None = None,
                     spatial: bool | dict = True, on_stage=None) -> ExploreToGraspResult:
    """Return strokes and grasps of the explore-to-grasp loop on ``backend``'s object.

    After each stroke: estimate with all strokes, mesh
    (:func:`meshing.reconstruct`), plan with ``lcb:<k>``
    (:func:`grasp_service.planner.plan`). Stop when the budget is spent, when
    the top grasps' mean lower-bound quality rose by less than ``min_gain``
    (relative) over the previous stroke's, or when every contact of the top
    grasps has a predicted SD at most ``contact_sd_threshold``. Otherwise the
    next stroke is proposed with the uncertain contacts as focus
    (``focus_xyz``, ``focus_weight``, ``focus_radius`` of
    :func:`friction_model.propose_stroke`).

    Parameters
    ----------
    budget, seed, first_stroke, cloud, views, normal_force, estimate_options, \
propose_options, spatial, on_stage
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
    focus_weight, focus_radius : float
        See :func:`friction_model.propose_stroke`.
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
                 estimate_options=estimate_options, propose_options=propose_options,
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
        opts = dict(loop.propose_options)
        if focus[0] is not None and len(focus[0]):
            opts.update(focus_xyz=focus[0], focus_weight=focus_weight,
                        focus_radius=focus_radius)
        return _on_faces(propose_stroke, loop.steps[-1].estimated if loop.steps else loop.prior,
                         touched_xyz=loop.touched(), strokes=loop.strokes(),
                         refused=loop.refused(), seed=seed + i + 97 * attempt,
                         **opts)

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
