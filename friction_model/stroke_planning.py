"""The stroke planner: which face to stroke next, and the stroke on it.

:func:`plan_stroke` is what the robot's exploration loop
(``robot_bridge.active_exploration``) and the service's ``next_stroke`` call:
the best stroke on the object's top (:func:`friction_model.face_strokes.propose_stroke`),
or, when no top stroke fits (a cup, a standing knife) or after the first stroke
a side face would teach more, the best on a vertical face the robot can press
from its side, or failing both a short top stroke (a bent tube, a scanned
animal). :func:`plan_random_stroke` makes the same choice of face for the
random baseline (:func:`friction_model.face_strokes.random_stroke`).

Frames: the robot base frame, its origin at the robot's base, the table the
``z = 0`` plane (heights above it in :class:`friction_model.params.SideStrokeParams`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from fgrasp_core.checks import InputError
from fgrasp_core.tolerances import NO_DIRECTION

from .color_classes import color_classes
from .estimated_cloud import EstimatedCloud
from .face_strokes import (
    TOP,
    StrokeProposal,
    check_count,
    check_estimated,
    check_length,
    check_planner_params,
    check_reach,
    check_stroke_geometry,
    propose_stroke,
    random_stroke,
)
from .params import PLANNER, SIDE, PlannerParams, SideStrokeParams
from .stroke_geometry import estimate_normals

__all__ = ["plan_stroke", "plan_random_stroke", "side_face_normals"]


def plan_stroke(estimated: EstimatedCloud, params: PlannerParams = PLANNER, *, seed: int = 0,
                touched_xyz=None, strokes=None, focus_xyz=None, refused=None,
                side: SideStrokeParams = SIDE) -> StrokeProposal:
    """Return the stroke to make next: on the top, on a side face, or a short one.

    With ``params.up`` set, the best stroke on that face
    (:func:`~friction_model.face_strokes.propose_stroke`). Otherwise the best on
    the top surface; when the object has no top a stroke fits on, the best on a
    side face the robot can press, at least ``side.min_side_height`` above the
    table; failing both, a short top stroke (``side.short_length``, then
    ``side.shortest_length`` with ``side.shortest_margin`` margins), and as the last
    resort those lengths again with ``side.short_search_candidates`` lines drawn at
    exactly that length (a small curved top: a 7 cm scanned duck's head). After the
    first stroke (``strokes`` not empty) the faces compete: in the order of
    preference below (the top, the side faces facing the base, those further round,
    the short top strokes) a proposal replaces the one kept when its score (the
    area-weighted variance it removes) is more than ``side.side_score_ratio`` times
    that one's, and a fallback (a tier the first-fit rule leaves untried once an
    earlier one fits) when it is more than ``side.fallback_score_ratio`` times: a
    band round the side, or the end of a bent tube only a short stroke fits on,
    that no stroke touched beats a top already stroked (``fallback_score_ratio``
    inf: the first tier that fits only).

    Side faces: first those facing the robot's base (at the origin) and turned
    ``side.side_turn`` deg either way, with normals within ``side.side_angle`` of
    horizontal; failing them those ``side.wide_turns`` round, then all of them with
    the wider band ``side.wide_side_angle`` (the robot follows a face up to
    ``side.max_press_tilt`` from the press). On an object too short for a vertical side
    stroke above ``side.min_side_height`` (less than ``side_min_length`` above it) a
    level one still fits where the wall rises ``side.side_margin`` above that floor.
    Once the robot has refused a stroke (``refused`` not empty), the ends and midpoint
    must lie where the cloud's fitted plane is within ``params.max_end_tilt`` of the
    press; when no face takes such a stroke the plan is made again without that test.
    For the first stroke, within a tier of side faces, a stroke above
    ``side.level_hand_height`` (pressed with the hand level, the flat of the
    fingertip on the face) is preferred to one reaching lower (the hand pitched,
    its rim on the face) unless the lower one runs over more colour classes: on
    the library mug a 2-10 cm stroke over glaze, band and glaze read the upper
    glaze 15 % low and scored 0.035 against 0.024 for the 5.7-10 cm one over the
    same colours; after it, the side faces' proposals compete on their score as the
    tiers do. A side stroke keeps ``side.side_margin`` from the face's edges,
    is at least ``side.side_min_length`` long, and its ends are set
    ``side.side_offset`` outside the measured face (depth noise on a thin wall can
    put a point nearer the inner surface than the outer one).

    Parameters
    ----------
    estimated : EstimatedCloud
        The current estimate (:func:`friction_model.uncertainty.prior_cloud` before
        any stroke).
    params : PlannerParams
        As :func:`~friction_model.face_strokes.propose_stroke`; on a side face
        ``up``, ``reach`` (``params.reach`` intersected with the space above the
        floor), ``top_angle``, ``margin``, ``length`` and ``avoid_radius`` are
        set as above.
    seed, touched_xyz, strokes, focus_xyz
        As :func:`~friction_model.face_strokes.propose_stroke`.
    refused : list of (ends (2, 3), up (3,) or None), optional
        Strokes the robot refused and the normal of the face each was on (None:
        any face): each face's proposals keep off the ends of those refused on
        it (normals within 45 deg, ``side.same_face``), by ``params.avoid_radius``
        on the top and ``side.side_avoid`` on a side face.
    side : SideStrokeParams

    Returns
    -------
    StrokeProposal
        ``up`` is the face's normal; the finger presses along ``-up``.

    Raises
    ------
    InputError
        Bad parameters, or no stroke fits on any face (the top's error).
    """
    check_estimated(estimated)
    check_planner_params(params)
    call = {"seed": seed, "touched_xyz": touched_xyz, "strokes": strokes,
            "focus_xyz": focus_xyz}
    return _pressable_first(estimated, params, side, refused, call, random=False)


def plan_random_stroke(estimated: EstimatedCloud, params: PlannerParams = PLANNER, *,
                       seed: int = 0, side: SideStrokeParams = SIDE) -> StrokeProposal:
    """Return a random stroke (the baseline of :func:`plan_stroke`) on the face
    :func:`plan_stroke` would choose without strokes so far: the top, else a side
    face (the level hand's heights first, no colour preference), else a short top
    stroke (:func:`friction_model.face_strokes.random_stroke` on it).

    Raises
    ------
    InputError
        As :func:`plan_stroke`.
    """
    check_estimated(estimated)
    check_stroke_geometry(params)
    return _pressable_first(estimated, params, side, None, {"seed": seed}, random=True)


def side_face_normals(xyz: np.ndarray, turns, side: SideStrokeParams = SIDE
                      ) -> list[np.ndarray]:
    """Return the (3,) outward normals of the vertical faces a finger can press from the
    robot's side (base at the origin) of the object ``xyz`` (n, 3): horizontal, turned
    ``turns`` (deg) from facing the base. (Further round a curved side the finger
    presses it obliquely: its samples on a glazed mug read 0.14 for 0.10 and the
    association drops them; ``side.side_turn`` is how far the first faces tried turn.)"""
    centre = np.asarray(xyz, float).mean(axis=0)
    radial = np.array([centre[0], centre[1], 0.0])
    norm = float(np.linalg.norm(radial))
    radial = radial / norm if norm > NO_DIRECTION else np.array([1.0, 0.0, 0.0])
    base = np.arctan2(-radial[1], -radial[0])
    return [np.array([np.cos(t), np.sin(t), 0.0]) for t in base + np.radians(turns)]


def _avoid(refused, up, side: SideStrokeParams):
    """Return the (a, 3) ends of the refused strokes made on the face whose normal is
    ``up`` (or of any face), or None without ``refused``."""
    if refused is None:
        return None
    u = np.asarray(up, float)
    ends = [np.asarray(e, float) for e, f_up in refused
            if f_up is None or float(np.dot(f_up, u)) > side.same_face]
    return np.concatenate(ends) if ends else np.zeros((0, 3))


def _no_face(top_error: InputError, top: float, lo: float, side: SideStrokeParams
             ) -> InputError:
    """Return the error of an object no face of which takes a stroke: the top's, then why
    no side face and no short top stroke did (``top``: the cloud's highest point, m)."""
    lowest = side.min_side_height + side.side_margin
    why_side = (f"the object is {top:.3f} m tall and a side stroke needs "
                f"{lowest:.3f} m (min_side_height {side.min_side_height:g} m + "
                f"side_margin {side.side_margin:g} m under the top edge)" if top < lowest else
                f"no side face takes a straight stroke of {side.side_min_length:g} m above "
                f"{side.min_side_height:g} m (too curved, out of reach, or next to a "
                f"refused stroke)")
    short = "" if lo <= side.short_length else (
        f"; nor does a short top stroke of {side.short_length:g} or "
        f"{side.shortest_length:g} m")
    return InputError(f"{top_error} (no side stroke either: {why_side}{short})",
                      field=top_error.field or "length", code="range")


def _region_colours(estimated: EstimatedCloud, color_tolerance: float) -> dict:
    """Return ``{region label: colour class}`` of the cloud's regions."""
    labels = np.unique(estimated.region)
    return dict(zip(labels.tolist(),
                    color_classes(estimated.cloud.rgb, estimated.region,
                                  chroma_tolerance=color_tolerance).tolist(), strict=True))


def _side_key(p: StrokeProposal, colours: dict, level: bool) -> tuple:
    """Return the preference of a side proposal: colour classes it runs over, then a
    level hand, then its score."""
    return (len({colours.get(int(r)) for r in p.regions}), level, p.score)


def _pressable_first(estimated: EstimatedCloud, params: PlannerParams,
                     side: SideStrokeParams, refused, call: dict, *, random: bool
                     ) -> StrokeProposal:
    """:func:`_on_faces`; once the robot has refused a stroke (``refused`` not empty),
    first with the cloud's tilt test (``params.max_end_tilt``) and, when no face takes a
    stroke with it, without it. When no face takes one either way, the last resort is
    :func:`_short_search`, always with the tilt test.

    The test steers a stroke's ends to where the robot can press (tuning seed 15: the
    first proposal caught on a ridge, the next ended 40 deg round and was refused), but
    it also moves strokes that would have run: applied to every first stroke it changed
    47 of 100 first strokes on seeds 2000-2099 and read the materials worse there (62
    -> 53 of 95 objects within 20 %), and on the held-out seeds 11 objects got worse and
    4 better. The fitted plane is off by up to 11 deg (95th percentile on the tuning
    seeds' captures), so without the test an object never goes without a stroke (tuning
    seeds 9 and 10: the only strokes that fit have an end the cloud shows more than 30
    deg round, and the robot ran both)."""
    passes = ([params] if refused and params.max_end_tilt is not None else []) \
        + [replace(params, max_end_tilt=None)]
    fitted = None if params.up is not None or estimated.cloud.normals is not None \
        else estimate_normals(estimated.cloud.xyz)  # every face is found from these
    error = None
    for face in passes:
        try:
            return _on_faces(estimated, face, side, refused, call, random=random,
                             fitted=fitted)
        except InputError as exc:
            error = exc
    if params.up is None:
        found = _short_search(_proposer(estimated, side, refused, call, random, fitted),
                              params, side)
        if found is not None:
            return found
    raise error


def _proposer(estimated: EstimatedCloud, side: SideStrokeParams, refused, call: dict,
              random: bool, fitted):
    """Return ``on(face params, up, avoid_radius=None) -> StrokeProposal``: the best (or a
    random) stroke on one face, off the ends of the strokes refused on it."""

    def on(face: PlannerParams, up, avoid_radius: float | None = None) -> StrokeProposal:
        if random:
            return random_stroke(estimated, face, fitted_normals=fitted, **call)
        avoid = _avoid(refused, up, side)
        if avoid is not None and avoid_radius is not None:
            face = replace(face, avoid_radius=avoid_radius)
        return propose_stroke(estimated, face, avoid_xyz=avoid, fitted_normals=fitted, **call)

    return on


def _short_search(on, params: PlannerParams, side: SideStrokeParams
                  ) -> StrokeProposal | None:
    """Return a short top stroke found by a wider search, or None: when no face takes a
    stroke, the short lengths again (those below ``lo``, else ``lo``), each drawn at
    exactly that length and with ``side.short_search_candidates`` candidates.

    The tiers above draw lengths up to ``params.length[1]`` (15 cm) and 1024 lines: on a
    small curved top (a 7 cm scanned duck's head, 3 cm across) a line longer than the
    face never fits, and 1 line in 4096 of 2 cm does. The search runs only where the
    planner would otherwise report that no stroke fits, so every stroke it made before
    is unchanged. Off the ends of a refused stroke by ``side.side_avoid``, as on a side
    face: the avoid radius of the top (3 cm) would cover such a face. With the tilt test
    of ``params`` (``max_end_tilt``, on by default) whether or not a stroke was refused:
    among 16384 lines a few pass the line tests by the depth noise alone (a 2 cm stroke
    on a dome 4 cm across, its start 48 deg round), and the cloud's fitted plane at the
    ends and midpoint tells them from a stroke on a face the finger can follow."""
    lo = check_length(params.length)[0]
    lengths = [(length, margin) for length, margin in
               ((side.short_length, params.margin),
                (side.shortest_length, side.shortest_margin)) if length < lo] \
        or [(lo, params.margin)]
    n = check_count(side.short_search_candidates, "short_search_candidates", 1, 1_000_000)
    for length, margin in lengths:
        face = replace(params, length=(length, length), margin=margin, n_candidates=n)
        try:
            return on(face, TOP, side.side_avoid)
        except InputError:
            continue
    return None


def _on_faces(estimated: EstimatedCloud, params: PlannerParams, side: SideStrokeParams,
              refused, call: dict, *, random: bool, fitted) -> StrokeProposal:
    """:func:`plan_stroke` (``random`` False) or :func:`plan_random_stroke` with the
    cloud's fitted normals ``fitted`` ((n, 3), or None when the cloud has normals)."""

    if params.up is not None:
        if random:
            return random_stroke(estimated, params, **call)
        return propose_stroke(estimated, params, avoid_xyz=_avoid(refused, params.up, side),
                              **call)
    on = _proposer(estimated, side, refused, call, random, fitted)

    top_p, first = None, None
    try:
        top_p = on(params, TOP)
    except InputError as exc:
        first = exc
    # after the first stroke the faces compete on the variance a stroke removes: a top of
    # one colour already stroked teaches nothing, a band round the side may be the
    # material no stroke has touched
    strokes = call.get("strokes")
    compare = (not random and math.isfinite(side.side_score_ratio)
               and strokes is not None and len(strokes) > 0)
    if top_p is not None and not compare:
        return top_p
    # every tier of faces and lengths, not only the first that fits, once a stroke was
    # made: the faces further round and the short top strokes may reach what it left
    every = compare and math.isfinite(side.fallback_score_ratio)
    lo, hi = check_length(params.length)
    user_reach = check_reach(params.reach)
    colours = None
    # the best of each tier tried, in order of preference, and whether the first-fit
    # rule would have left it untried (a fallback)
    tiers: list[tuple[StrokeProposal, bool]] = []
    # the faces looking at the base first, pressed square; failing them (a small curved
    # object: a duck, a lying bent tube) the faces further round, with a wider band of
    # normals (the robot follows a face up to max_press_tilt from the press)
    top = float(estimated.cloud.xyz[:, 2].max())
    facing = (0.0, -side.side_turn, side.side_turn)
    for turns, angle in ((facing, side.side_angle), (tuple(side.wide_turns), side.side_angle),
                         (facing + tuple(side.wide_turns), side.wide_side_angle)):
        if tiers and not every:
            break
        best, best_key = None, None
        # the level hand's floor needs room for a vertical stroke; the lowest floor only
        # for a level one (a short box, a lying tube: side_margin under the top edge),
        # whose length the line test checks
        for floor, room in ((side.level_hand_height, side.side_min_length),
                            (side.min_side_height, side.side_margin)):
            if top < floor + room:
                continue  # no side stroke fits above this floor
            box = np.array([[-1e3, -1e3, floor], [1e3, 1e3, 1e3]])
            if user_reach is not None:
                box = np.stack([np.maximum(box[0], user_reach[0]),
                                np.minimum(box[1], user_reach[1])])
            level = floor >= side.level_hand_height
            for up in side_face_normals(estimated.cloud.xyz, turns, side):
                face = replace(params, up=up, reach=box,
                               top_angle=min(params.top_angle, angle),
                               margin=max(params.margin, side.side_margin),
                               length=(min(lo, side.side_min_length),
                                       max(hi, side.side_min_length)))
                try:
                    p = on(face, up, side.side_avoid)
                except InputError:
                    continue
                if random:
                    key = (level, 0.0)
                elif compare:
                    # after a stroke, the variance it removes, which counts the colours it
                    # teaches: counting the classes crossed first preferred a line over a
                    # learned colour and an untouched one's edge to a line down the middle
                    # of the untouched one (validation seed 2003: scores 7.2e-4 against
                    # 1.6e-3). Before the force was split about the finger's motion, the
                    # faces further round that this reaches over-read (1.05 read 1.38),
                    # and it did worse (generalise_side_by_score_rejected.json)
                    key = (p.score,)
                else:
                    if colours is None:
                        colours = _region_colours(estimated, params.color_tolerance)
                    key = _side_key(p, colours, level)
                if best is None or key > best_key:
                    # ends just outside the measured face: on a thin wall (a cup) depth
                    # noise can put a point nearer the inner surface than the outer one
                    best, best_key = replace(p, start=p.start + side.side_offset * up,
                                             end=p.end + side.side_offset * up), key
            if best is not None and random:
                break  # the baseline draws where it can, level first; no colour preference
        if best is not None:
            tiers.append((best, bool(tiers)))
    if (every or (top_p is None and not tiers)) and lo > side.short_length:
        # a curved object with neither a flat top nor a flat side (a bent tube lying, a
        # duck): a short stroke along the top still fits where a 4 cm chord leaves it,
        # and failing that a 2 cm one with 5 mm margins
        for short, margin in ((side.short_length, None),
                              (side.shortest_length, side.shortest_margin)):
            face = replace(params, length=(short, max(hi, short)),
                           **({} if margin is None else {"margin": margin}))
            try:
                tiers.append((on(face, TOP), top_p is not None or bool(tiers)))
            except InputError:
                continue
            if not every:
                break
    pool = ([] if top_p is None else [(top_p, False)]) + tiers
    if not pool:
        raise _no_face(first, top, lo, side)
    if not compare:
        return pool[0][0]
    # a proposal later in the order of preference replaces the one kept when it removes
    # more than side_score_ratio times its variance, a fallback (further round, shorter:
    # pressed obliquely, fewer samples) fallback_score_ratio times
    chosen = pool[0][0]
    for p, fallback in pool[1:]:
        ratio = side.fallback_score_ratio if fallback else side.side_score_ratio
        if p.score > ratio * chosen.score:
            chosen = p
    return chosen
