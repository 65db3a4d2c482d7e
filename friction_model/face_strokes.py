"""The best straight stroke on one face of the object, and a random one (the baseline).

:func:`propose_stroke` looks at an :class:`EstimatedCloud` and proposes the
straight stroke on one face (points whose normal is within
``params.top_angle`` of ``params.up``, the top by default) that most reduces
the expected uncertainty (:mod:`friction_model.stroke_gain`). While no stroke
has found an edge within one colour, lines parallel to earlier strokes score
less. Every candidate is scored at once (one distance matrix per chunk of
candidates), then two rounds of local search vary the best; the choice is
deterministic for a seed. :func:`random_stroke` draws a straight stroke on
the same face at random.

Both take their settings from a :class:`friction_model.params.PlannerParams`
(default :data:`friction_model.params.PLANNER`) and the situation (what was
touched, the strokes so far, the points to focus on or avoid) as keywords.
Which face to stroke - the top, a side face the robot can press, a shorter
stroke on a curved object - is :mod:`friction_model.stroke_planning`'s choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fgrasp_core.checks import InputError, check_array, check_points, check_positive
from fgrasp_core.tolerances import DIVISION_FLOOR

from .estimated_cloud import EstimatedCloud
from .params import PLANNER, PlannerParams
from .stroke_gain import edge_within_a_colour, line_cover, line_scores, region_gains
from .stroke_geometry import (
    StrokeSurface,
    n_covered,
    segment_distance,
    stroke_surface,
    surface_tilt,
    unit_vector,
    validate_lines,
)

__all__ = ["StrokeProposal", "propose_stroke", "random_stroke", "check_estimated",
           "check_length", "check_reach", "check_stroke_geometry", "check_planner_params",
           "check_count", "DEFAULT_STROKE_LENGTH",
           "TOP"]

#: Bounds (m) of a proposed stroke's length (the library strokes are up to 15 cm).
DEFAULT_STROKE_LENGTH = PLANNER.length
#: The world's up: the face a stroke runs on when ``PlannerParams.up`` is None.
TOP = (0.0, 0.0, 1.0)
_RANDOM_BATCH = 128     # random-stroke draws tested at once
_REFINE_ROUNDS = 2      # rounds of local search around the best candidates
_REFINE_TOP = 32        # best candidates varied per round
_REFINE_VARIANTS = 8    # variants of each


@dataclass(frozen=True, eq=False)
class StrokeProposal:
    """A straight stroke to run next, and why.

    Attributes
    ----------
    start, end : (3,) float64
        End points on the face, robot base frame, m.
    score : float
        Area-weighted predicted variance the stroke is expected to remove
        (m^2 x mu^2, times the focus weights when a focus was given).
    expected_sd_reduction : float
        Expected drop of :func:`friction_model.uncertainty.area_weighted_sd` if
        every region the stroke crosses became as well known as the explored
        ones are now.
    n_points_covered : int
        Cloud points within ``finger_radius`` of the line.
    regions : tuple of int
        Regions the stroke crosses (at least ``min_region_points`` covered).
    new_regions : tuple of int
        Of those, the ones no previous stroke touched.
    length : float
        m.
    focus_distance : float
        Smallest distance (m) from the line to a focus point (NaN without focus).
    n_candidates : int
        Candidate lines tried (drawn, then varied around the best).
    n_valid : int
        Candidates lying on the face, inside ``reach``.
    seed : int
    up : (3,) float64
        Unit normal of the face the stroke runs on (the finger presses along ``-up``).
    """

    start: np.ndarray
    end: np.ndarray
    score: float
    expected_sd_reduction: float
    n_points_covered: int
    regions: tuple
    new_regions: tuple
    length: float
    focus_distance: float
    n_candidates: int
    n_valid: int
    seed: int
    up: np.ndarray = field(default_factory=lambda: np.array(TOP))

    def to_dict(self) -> dict:
        """Return the JSON-ready form (NaN becomes None)."""
        fd = self.focus_distance
        return {"start": [float(x) for x in self.start], "end": [float(x) for x in self.end],
                "score": float(self.score),
                "expected_sd_reduction": float(self.expected_sd_reduction),
                "n_points_covered": int(self.n_points_covered),
                "regions": [int(r) for r in self.regions],
                "new_regions": [int(r) for r in self.new_regions],
                "length": float(self.length),
                "focus_distance": None if not math.isfinite(fd) else float(fd),
                "n_candidates": int(self.n_candidates), "n_valid": int(self.n_valid),
                "seed": int(self.seed), "up": [float(x) for x in self.up]}


# ---------------------------------------------------------------------- checks
def check_estimated(estimated) -> EstimatedCloud:
    """Return ``estimated`` after checking it is a non-empty EstimatedCloud."""
    if not isinstance(estimated, EstimatedCloud):
        raise InputError(f"estimated: expected an EstimatedCloud, got "
                         f"{type(estimated).__name__}", field="estimated", code="format")
    if len(estimated) == 0:
        raise InputError("estimated: has no points", field="estimated", code="empty")
    return estimated


def check_length(length) -> tuple[float, float]:
    """Return ``(min, max)`` stroke length (m) after checking 0.01 <= min <= max <= 0.3."""
    try:
        lo, hi = (float(x) for x in length)
    except (TypeError, ValueError):
        raise InputError(f"length: expected (min, max) in m, got {length!r}", field="length",
                         code="format") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.01 <= lo <= hi <= 0.3):
        raise InputError(f"length: need 0.01 <= min <= max <= 0.3 m, got ({lo}, {hi})",
                         field="length", code="range")
    return lo, hi


def check_reach(reach) -> np.ndarray | None:
    """Return the (2, 3) box ``[[xmin, ymin, zmin], [xmax, ymax, zmax]]`` (m), or None."""
    if reach is None:
        return None
    box = check_array(reach, "reach", (2, 3))
    if np.any(box[0] > box[1]):
        raise InputError(f"reach: expected [[xmin, ymin, zmin], [xmax, ymax, zmax]] with "
                         f"min <= max, got {box.tolist()}", field="reach", code="range")
    return box


def check_count(value, name: str, lo: int, hi: int) -> int:
    """Return ``value`` as an int after checking it is one in [``lo``, ``hi``] (a bool is
    not); the error names ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= value <= hi:
        raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}",
                         field=name, code="range")
    return int(value)


def _check_unit_interval(value, name: str) -> None:
    if not 0.0 <= float(value) <= 1.0:
        raise InputError(f"{name} must be in [0, 1], got {value!r}", field=name, code="range")


def check_stroke_geometry(params: PlannerParams
                          ) -> tuple[float, float, np.ndarray, np.ndarray | None]:
    """Check the settings :func:`random_stroke` uses (the stroke and its face); return
    ``(min length, max length, unit up, reach box or None)``.

    Raises
    ------
    InputError
        Not a PlannerParams, or naming the first bad field.
    """
    if not isinstance(params, PlannerParams):
        raise InputError(f"params: expected a PlannerParams, got {type(params).__name__}",
                         field="params", code="format")
    lo, hi = check_length(params.length)
    check_positive(params.finger_radius, "finger_radius")
    check_positive(params.voxel_size, "voxel_size")
    margin = params.margin
    if not (math.isfinite(float(margin)) and margin >= 0):
        raise InputError(f"margin must be a finite number >= 0 m, got {margin!r}",
                         field="margin", code="range")
    if not 0.0 < float(params.top_angle) < 90.0:
        raise InputError(f"top_angle must be in (0, 90) degrees, got {params.top_angle!r}",
                         field="top_angle", code="range")
    tilt = params.max_end_tilt
    if tilt is not None and not (isinstance(tilt, int | float | np.number)
                                 and not isinstance(tilt, bool) and 0.0 < float(tilt) <= 90.0):
        raise InputError(f"max_end_tilt must be None or in (0, 90] degrees, got {tilt!r}",
                         field="max_end_tilt", code="range")
    check_positive(params.tilt_radius, "tilt_radius")
    up = unit_vector(TOP if params.up is None else params.up, "up")
    return lo, hi, up, check_reach(params.reach)


def check_planner_params(params: PlannerParams) -> PlannerParams:
    """Return ``params`` after checking every setting :func:`propose_stroke` uses.

    Raises
    ------
    InputError
        Not a PlannerParams, or naming the first bad field.
    """
    _check_all(params)
    return params


def _check_all(params: PlannerParams) -> tuple[float, float, np.ndarray, np.ndarray | None]:
    """Check every setting :func:`propose_stroke` uses; return
    :func:`check_stroke_geometry`'s."""
    geometry = check_stroke_geometry(params)
    check_count(params.n_candidates, "n_candidates", 1, 1_000_000)
    check_count(params.min_region_points, "min_region_points", 1, 1_000_000)
    _check_unit_interval(params.revisit_weight, "revisit_weight")
    _check_unit_interval(params.color_weight, "color_weight")
    check_positive(params.color_tolerance, "color_tolerance")
    _check_unit_interval(params.direction_diversity, "direction_diversity")
    check_positive(params.avoid_radius, "avoid_radius")
    if not (math.isfinite(float(params.focus_weight)) and params.focus_weight >= 0):
        raise InputError(f"focus_weight must be a finite number >= 0, got "
                         f"{params.focus_weight!r}", field="focus_weight", code="range")
    check_positive(params.focus_radius, "focus_radius")
    check_positive(params.informed_sd, "informed_sd")
    if not isinstance(params.credit_kept_samples, bool | np.bool_):
        raise InputError(f"credit_kept_samples must be True or False, got "
                         f"{params.credit_kept_samples!r}", field="credit_kept_samples",
                         code="format")
    if not isinstance(params.teach_brushed, bool | np.bool_):
        raise InputError(f"teach_brushed must be True or False, got "
                         f"{params.teach_brushed!r}", field="teach_brushed",
                         code="format")
    check_positive(params.kept_sample_radius, "kept_sample_radius")
    return geometry


def _check_strokes(strokes) -> np.ndarray:
    """Return the (k, 3) unit directions of previous strokes (k, 2, 3); (0, 3) for None."""
    if strokes is None:
        return np.zeros((0, 3))
    try:
        arr = np.asarray(strokes, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("strokes: expected (k, 2, 3) start and end points in m",
                         field="strokes", code="format") from None
    if arr.size == 0:
        return np.zeros((0, 3))
    if arr.ndim != 3 or arr.shape[1:] != (2, 3):
        raise InputError(f"strokes: expected shape (k, 2, 3) (start, end per stroke), got "
                         f"{arr.shape}", field="strokes", code="shape")
    if not np.isfinite(arr).all():
        raise InputError("strokes: contains NaN or infinity", field="strokes", code="range")
    d = arr[:, 1] - arr[:, 0]
    n = np.linalg.norm(d, axis=1)
    if np.any(n < 1e-6):
        raise InputError("strokes: a stroke starts where it ends", field="strokes",
                         code="range")
    return d / n[:, None]


def _check_normals(normals, n: int) -> np.ndarray | None:
    return None if normals is None else check_array(normals, "fitted_normals", (n, 3))


def _no_line(lo: float, margin: float, reach) -> InputError:
    where = "" if reach is None else f" inside reach {np.round(reach, 3).tolist()}"
    return InputError(f"no straight stroke of {lo:g} m (plus {margin:g} m margins) fits on the "
                      f"object's top surface{where}; shorten length or widen reach",
                      field="length", code="range")


def _pressable(estimated: EstimatedCloud, up: np.ndarray, params: PlannerParams):
    """Return ``test(start (n, 3), end (n, 3)) -> (n,) bool``: the lines whose ends and
    midpoint lie where the cloud's surface (:func:`friction_model.stroke_geometry.surface_tilt`
    over ``params.tilt_radius``) is tilted at most ``params.max_end_tilt`` deg from
    ``up``, the face the finger presses (every line when ``max_end_tilt`` is None)."""
    limit = params.max_end_tilt
    if limit is None:
        return lambda start, end: np.ones(len(start), bool)
    from scipy.spatial import cKDTree

    xyz = estimated.cloud.xyz
    tree = cKDTree(xyz)

    def test(start, end):
        pts = np.concatenate([start, 0.5 * (start + end), end])
        tilt = surface_tilt(xyz, tree, pts, up, float(params.tilt_radius)).reshape(3, -1)
        # too few points to fit (a sparse grazing face): the support test decides
        return ~(np.nan_to_num(tilt, nan=0.0) > float(limit)).any(axis=0)

    return test


# ---------------------------------------------------------------------- candidates
def _draw(surf: StrokeSurface, rng: np.random.Generator, n: int, lo: float, hi: float,
          weight: np.ndarray | None, axis_spread: float):
    """Return candidate centres (n, 2), unit directions (n, 2) and lengths (n,), in face xy."""
    if weight is not None and weight.sum() > 0:
        # half the centres where the weight is, half uniform over the surface
        m = n // 2
        p = weight / weight.sum()
        c = np.concatenate([rng.choice(len(surf.xy), m, p=p),
                            rng.choice(len(surf.xy), n - m)])
    else:
        c = rng.choice(len(surf.xy), n)
    # half the directions along the surface's long axis (a handle, a blade, the
    # strip of a cup's side that faces the finger), half uniform
    cov = np.cov(surf.xy.T)
    _, v = np.linalg.eigh(cov)
    axis = math.atan2(v[1, 1], v[0, 1])
    phi = rng.uniform(0.0, math.pi, n)
    half = n // 2
    phi[:half] = axis + rng.normal(0.0, math.radians(axis_spread), half)
    length = rng.uniform(lo, hi, n)
    return surf.xy[c], np.column_stack([np.cos(phi), np.sin(phi)]), length


def _variants(lines, top: np.ndarray, rng: np.random.Generator, lo: float, hi: float):
    """Return (centre, direction, length) of :data:`_REFINE_VARIANTS` variants of each
    line ``top`` indexes: moved along itself by up to 2 cm, turned by 1.5 deg (SD),
    half of them at the longest length."""
    centre, direction, lens = (x[top] for x in lines)
    v = _REFINE_VARIANTS
    n = len(top) * v
    c = np.repeat(centre, v, axis=0)
    d = np.repeat(direction, v, axis=0)
    L = np.repeat(lens, v)
    shift = rng.uniform(-0.02, 0.02, n)
    c = c + shift[:, None] * d
    turn = rng.normal(0.0, math.radians(1.5), n)
    cos, sin = np.cos(turn), np.sin(turn)
    d = np.column_stack([cos * d[:, 0] - sin * d[:, 1], sin * d[:, 0] + cos * d[:, 1]])
    L = np.where(np.arange(n) % 2 == 0, hi, np.clip(L + rng.uniform(-0.01, 0.02, n), lo, hi))
    return c, d, L


def _proposal(surf, params, gain, start, end, length, cover, *, score, sd_red,
              focus_distance, n_candidates, n_valid, seed) -> StrokeProposal:
    crossed = np.flatnonzero(cover)
    return StrokeProposal(start=start, end=end, score=float(score),
                          expected_sd_reduction=float(sd_red),
                          n_points_covered=n_covered(surf, start, end, params.finger_radius,
                                                     params.cover_dz),
                          regions=tuple(int(x) for x in gain.labels[crossed]),
                          new_regions=tuple(int(x) for x in gain.labels[crossed[
                              gain.new[crossed]]]),
                          length=float(length), focus_distance=float(focus_distance),
                          n_candidates=int(n_candidates), n_valid=int(n_valid),
                          seed=int(seed), up=surf.frame[2].copy())


# ---------------------------------------------------------------------- planners
def propose_stroke(estimated: EstimatedCloud, params: PlannerParams = PLANNER, *,
                   seed: int = 0, touched_xyz=None, strokes=None, focus_xyz=None,
                   avoid_xyz=None, fitted_normals=None) -> StrokeProposal:
    """Return the straight stroke on one face that most reduces the expected uncertainty.

    Parameters
    ----------
    estimated : EstimatedCloud
        Object points with ``mu_var``, ``region`` and ``explored`` (base frame, m);
        e.g. ``EstimatedCloud.from_ply(...)`` of ``fgrasp estimate``'s output.
    params : PlannerParams
        The settings (:class:`friction_model.params.PlannerParams`, whose fields
        say what each does): the face (``up``, ``top_angle``), the stroke
        (``length``, ``margin``, ``finger_radius``, ``reach``), the search
        (``n_candidates`` lines drawn - centres on the face, half of them where
        the expected gain is, half the directions along the face's long axis,
        random lengths - then two rounds of local search varying the 32 best
        eight ways each) and the score (``color_weight``, ``color_tolerance``,
        ``revisit_weight``, ``direction_diversity``, ``focus_weight``,
        ``focus_radius``, ``avoid_radius``, ``min_region_points``, ``voxel_size``).
    seed : int
        Seed of the candidates; same inputs and seed give the same stroke.
    touched_xyz : (k, 3) float, optional
        Contact points of previous strokes; their regions count as known
        (beside the ``explored`` mask).
    strokes : (k, 2, 3) float, optional
        Start and end (m) of the strokes so far. While no stroke has found two
        frictions within one colour class (the explored regions of every class
        agree within ``params.edge_mu``), a line's score is multiplied by ``1 -
        direction_diversity * |cos a|``, ``a`` its smallest angle to a previous
        stroke: two materials of one colour differ only in where their edge
        runs, and a stroke parallel to an earlier one cannot cross an edge
        parallel to that one either. Once such an edge is found, strokes
        parallel to the one that crossed it trace it, and the factor is off.
    focus_xyz : (f, 3) float, optional
        Points where the uncertainty matters most (e.g. planned grasp contacts):
        the variance of points near them is weighted by
        ``1 + focus_weight * exp(-d^2 / (2 focus_radius^2))``, and when any
        valid line passes within ``focus_radius`` of a focus point only such
        lines are kept.
    avoid_xyz : (a, 3) float, optional
        End points of strokes the robot refused (out of reach, the arm would
        touch the table): no line may start or end within ``params.avoid_radius``
        (m) of one.
    fitted_normals : (n, 3) float, optional
        Outward unit normals of the cloud's points already fitted
        (:func:`friction_model.stroke_geometry.estimate_normals`), used when the cloud
        has none, so that planning on several faces fits them once.

    Returns
    -------
    StrokeProposal
        The valid line of highest score; among lines within ``params.near_best``
        (of the spread of the candidates' scores) of the best, the one crossing
        fewest already-touched regions, then the longest. The score is ``(1 -
        color_weight)`` times the gain of the regions the line crosses plus
        ``color_weight`` times the gain of the regions of each colour class
        times the share of it the line teaches (:func:`friction_model.stroke_gain.line_cover`).

    Raises
    ------
    InputError
        Bad parameters, a cloud without the face, or no valid line (the face is
        smaller than ``length[0]`` plus margins, or out of ``reach``).
    """
    check_estimated(estimated)
    lo, hi, up, reach_box = _check_all(params)
    if touched_xyz is not None:
        touched_xyz = check_points(touched_xyz, "touched_xyz", allow_empty=True)
    previous = _check_strokes(strokes)
    if avoid_xyz is not None:
        avoid_xyz = check_points(avoid_xyz, "avoid_xyz", allow_empty=True)
    if focus_xyz is not None:
        focus_xyz = check_points(focus_xyz, "focus_xyz", allow_empty=True)
    fitted_normals = _check_normals(fitted_normals, len(estimated))
    surf = stroke_surface(estimated, up, float(params.top_angle), params, fitted_normals)
    margin, avoid_radius = params.margin, params.avoid_radius
    focus_radius = params.focus_radius
    gain = region_gains(estimated, touched_xyz, params, focus_xyz)
    point_gain = gain.var_gain[gain.region_index[surf.top]]
    rng = np.random.default_rng(seed)
    diversity = float(params.direction_diversity) if (
        len(previous) and not edge_within_a_colour(estimated, gain, params.edge_mu)) else 0.0
    pressable = _pressable(estimated, up, params)

    def evaluate(lines):
        centre, direction, lens = lines
        ok, start, end = validate_lines(surf, centre, direction, lens, margin, reach_box,
                                        params)
        if ok.any():
            ok[ok] &= pressable(start[ok], end[ok])
        if avoid_xyz is not None and len(avoid_xyz):
            for p in (start, end):
                d = np.linalg.norm(p[:, None, :] - avoid_xyz[None, :, :], axis=2)
                ok &= d.min(axis=1) > avoid_radius
        valid = np.flatnonzero(ok)
        focus_d = np.full(len(valid), np.nan)
        if len(valid) and focus_xyz is not None and len(focus_xyz):
            focus_d = segment_distance(focus_xyz, start[valid], end[valid]).min(axis=1)
        cover, taught = line_cover(surf, start[valid], end[valid], params.min_region_points,
                                   gain, params)
        score, sd_red = line_scores(cover, taught, gain, float(params.color_weight))
        if diversity > 0 and len(valid):
            d = end[valid] - start[valid]
            d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), DIVISION_FLOOR)
            score = score * (1.0 - diversity * np.abs(d @ previous.T).max(axis=1))
        return ok, start, end, valid, focus_d, cover, score, sd_red

    def eligible(focus_d):
        # near a focus point when any line is, else every valid line
        near = focus_d <= focus_radius
        return near if near.any() else np.ones(len(focus_d), bool)

    lines = _draw(surf, rng, params.n_candidates, lo, hi, point_gain, params.axis_spread)
    pool = list(evaluate(lines))
    if len(pool[3]) == 0:
        raise _no_line(lo, margin, reach_box)
    for _ in range(_REFINE_ROUNDS):
        # the best lines, shifted along themselves, lengthened and turned a little: a
        # line across three materials of a hammer fits in a window a few mm wide;
        # only the variants are scored, then joined to the pool
        valid, focus_d, score = pool[3], pool[4], pool[6]
        keep = np.flatnonzero(eligible(focus_d))
        top = valid[keep[np.argsort(-score[keep], kind="stable")[:_REFINE_TOP]]]
        new = _variants(lines, top, rng, lo, hi)
        more = evaluate(new)
        offset = len(lines[0])
        lines = tuple(np.concatenate([a, b]) for a, b in zip(lines, new, strict=True))
        pool = [np.concatenate([a, b + offset if k == 3 else b])
                for k, (a, b) in enumerate(zip(pool, more, strict=True))]
    ok, start, end, valid, focus_d, cover, score, sd_red = pool
    keep = eligible(focus_d)
    valid, focus_d, cover, score, sd_red = (x[keep] for x in (valid, focus_d, cover, score,
                                                              sd_red))
    lens = lines[2]
    # among the lines near the best score, the one re-touching least of what is
    # known, then the longer, then the first drawn
    overlap = cover.astype(float) @ (~gain.new).astype(float)
    # (near_best of the spread between the worst and the best line: a gain every line
    # shares, such as one colour covering the whole object, does not widen it)
    near_best = score >= score.max() - params.near_best * (score.max() - score.min())
    best = int(np.lexsort((-lens[valid], overlap, ~near_best))[0])
    i = valid[best]
    return _proposal(surf, params, gain, start[i], end[i], lens[i], cover[best],
                     score=score[best], sd_red=sd_red[best], focus_distance=focus_d[best],
                     n_candidates=len(lens), n_valid=ok.sum(), seed=seed)


def random_stroke(estimated: EstimatedCloud, params: PlannerParams = PLANNER, *,
                  seed: int = 0, max_tries: int = 4096, fitted_normals=None) -> StrokeProposal:
    """Return a random straight stroke on one face (the baseline of :func:`propose_stroke`).

    Centre uniform over the face's points, direction uniform, length uniform in
    ``params.length``; the first of up to ``max_tries`` draws that lies on the
    face (the tests of :func:`propose_stroke`: ``length``, ``margin``, ``reach``,
    ``up``, ``top_angle``) is returned, scored as :func:`propose_stroke` would
    score it with ``color_weight=0`` (no previous strokes considered).
    Draws are tested in batches of 128, so ``n_candidates`` of the result
    counts the draws made and ``n_valid`` the valid ones in the last batch.
    ``fitted_normals`` as :func:`propose_stroke`.

    Raises
    ------
    InputError
        As :func:`propose_stroke`.
    """
    max_tries = check_count(max_tries, "max_tries", 1, 1_000_000)
    check_estimated(estimated)
    lo, hi, up, reach_box = check_stroke_geometry(params)
    fitted_normals = _check_normals(fitted_normals, len(estimated))
    surf = stroke_surface(estimated, up, float(params.top_angle), params, fitted_normals)
    rng = np.random.default_rng(seed)
    pressable = _pressable(estimated, up, params)
    tried, n_ok = 0, 0
    while tried < max_tries:
        # batches of draws, so a roomy surface costs one small batch
        m = min(_RANDOM_BATCH, max_tries - tried)
        centre, direction, lens = _draw(surf, rng, m, lo, hi, None, params.axis_spread)
        ok, start, end = validate_lines(surf, centre, direction, lens, params.margin,
                                        reach_box, params)
        if ok.any():
            ok[ok] &= pressable(start[ok], end[ok])
        tried += m
        if ok.any():
            n_ok = int(ok.sum())
            break
    else:
        raise _no_line(lo, params.margin, reach_box)
    i = int(np.flatnonzero(ok)[0])
    plain = replace(params, revisit_weight=0.0)
    gain = region_gains(estimated, None, plain)
    cover = line_cover(surf, start[i:i + 1], end[i:i + 1], plain.min_region_points, gain,
                       plain)[0][0]
    return _proposal(surf, params, gain, start[i], end[i], lens[i], cover,
                     score=cover @ gain.var_gain, sd_red=cover @ gain.sd_gain,
                     focus_distance=float("nan"), n_candidates=tried, n_valid=n_ok, seed=seed)
