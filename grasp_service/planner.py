"""The friction-aware grasp planner: antipodal sampling, hand poses, FCL checks, Ferrari-Canny.

``plan(mesh, friction=...)`` returns ranked grasps and, for every candidate it
threw away, the stage that threw it away - so "no grasp found" always comes
with a reason.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field, replace

import numpy as np

from fgrasp_core.checks import InputError
from fgrasp_core.tolerances import COMPARISON_SLACK, DIVISION_FLOOR
from meshing.friction_mesh import FrictionMesh

from .grasp import FrictionMode, Grasp
from .gripper import PandaHand
from .hold import DEFAULT_GRIP_FORCE, HoldParams
from .hold_scores import check_rank, hold_summary, pad_model, rank_order, score_contacts
from .object_mass import MassEstimate, estimate_mass
from .params import METRIC, SAMPLER
from .planning_cache import PLANNING_CACHE, PlanningCache, build_structures
from .quality import QualityParams, ferrari_canny_l1_batch
from .sampler import sample_antipodal_pairs

__all__ = ["PlanResult", "plan", "REJECTION_STAGES", "MAX_SAMPLES"]

log = logging.getLogger(__name__)

#: Rejection stages in pipeline order (keys of ``PlanResult.rejections``). ``qhull_failed``:
#: qhull could not build the wrench hull even with joggled input, so the quality is
#: unknown (not counted as ``no_force_closure``).
REJECTION_STAGES = ("ray_escaped", "outside_cone", "width", "approach_tilt", "support_plane",
                    "collision", "palm_margin", "qhull_failed", "no_force_closure",
                    "duplicate")
#: Upper bound on ``n_samples`` for one call.
MAX_SAMPLES = 200_000
# Ranking by p_hold, this many candidates beyond top_k get the full p_hold estimate (the
# rest are ranked by its first-order estimate), so duplicates do not empty the top k.
_P_HOLD_MARGIN = 5


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Ranked grasps and the account of every candidate not returned.

    Attributes
    ----------
    grasps : tuple of Grasp
        Best first; at most ``top_k``.
    rejections : dict of str -> int
        Candidates rejected at each stage (:data:`REJECTION_STAGES`);
        ``n_candidates == sum(rejections.values()) + n_valid``.
    timing : dict of str -> float
        Seconds spent in each stage, and ``total``.
    friction_mode : str
    n_samples : int
        Surface points sampled.
    n_candidates : int
        Contact pairs considered: a sample's ray gives one for its first exit
        and one more when it leaves the object again farther out, within reach.
    n_valid : int
        Candidates that passed every stage (before the top-k cut).
    contact_faces : (len(grasps), 2) int
        Mesh face of each returned grasp's contacts.
    """

    grasps: tuple[Grasp, ...]
    rejections: dict[str, int]
    timing: dict[str, float]
    friction_mode: str
    n_samples: int
    n_candidates: int
    n_valid: int
    contact_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    rank: str = "quality"
    object_mass: MassEstimate | None = None

    def to_dict(self) -> dict:
        """Return the JSON document of ``fgrasp plan --json``."""
        doc = {"grasps": [g.to_dict() for g in self.grasps],
               "rejections": dict(self.rejections),
               "timing": {k: round(float(v), 6) for k, v in self.timing.items()},
               "friction_mode": self.friction_mode,
               "n_samples": self.n_samples, "n_candidates": self.n_candidates,
               "n_valid": self.n_valid, "rank": self.rank}
        if self.object_mass is not None:
            doc["object_mass"] = self.object_mass.to_dict()
            doc["hold_summary"] = hold_summary(self.grasps, self.rank)
        return doc

    @property
    def hold_warning(self) -> str | None:
        """The sentence saying no returned grasp is predicted to hold, else None
        (``hold_summary``'s ``warning``; None without hold scores)."""
        if self.object_mass is None:
            return None
        return hold_summary(self.grasps, self.rank)["warning"]

    def explain(self) -> str:
        """Return one sentence saying where the candidates went."""
        parts = [f"{v} {k.replace('_', ' ')}" for k, v in self.rejections.items() if v]
        lost = ", ".join(parts) if parts else "none rejected"
        return (f"{self.n_samples} samples, {self.n_candidates} candidates: {self.n_valid} "
                f"valid grasps; rejected: {lost}")


def _approach_frames(closing: np.ndarray, n_approaches: int) -> np.ndarray:
    """Return rotations ``(b, A, 3, 3)`` with +y = closing axis, approaches ordered top-down first.

    The first approach is the one nearest to straight down (world -z); the
    others turn about the closing axis in steps of ``2 pi / A``, alternating
    sides so that a search in order tries the most top-down ones first.
    """
    y = closing
    down = np.array([0.0, 0.0, -1.0])
    a = down - (y @ down)[:, None] * y
    norm = np.linalg.norm(a, axis=1)
    vertical = norm < 1e-6
    if vertical.any():  # closing axis vertical: any horizontal approach
        alt = np.array([1.0, 0.0, 0.0]) - y[vertical, 0:1] * y[vertical]
        a[vertical] = alt
        norm[vertical] = np.linalg.norm(alt, axis=1)
    a /= norm[:, None]
    b = np.cross(y, a)
    steps = np.arange(n_approaches)
    # 0, +1, -1, +2, -2, ... steps about the closing axis.
    signed = np.where(steps % 2 == 1, (steps + 1) // 2, -(steps // 2))
    ang = 2.0 * np.pi * signed / n_approaches
    z = (np.cos(ang)[None, :, None] * a[:, None, :] + np.sin(ang)[None, :, None] * b[:, None, :])
    yy = np.broadcast_to(y[:, None, :], z.shape)
    x = np.cross(yy, z)
    return np.stack([x, yy, z], axis=-1)


def _check_plan_args(n_samples, top_k, n_approaches):
    for name, value, lo, hi in (("n_samples", n_samples, 1, MAX_SAMPLES),
                                ("top_k", top_k, 1, 10_000),
                                ("n_approaches", n_approaches, 1, 64)):
        if isinstance(value, bool) or int(value) != value or not lo <= value <= hi:
            raise InputError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}",
                             field=name, code="range")


def plan(mesh: FrictionMesh, *, friction: str | FrictionMode = "estimated",
         n_samples: int = SAMPLER.n_samples, top_k: int = SAMPLER.top_k, seed: int | None = 0,
         n_approaches: int = SAMPLER.n_approaches, num_edges: int = METRIC.num_edges,
         contact_radius: float = METRIC.contact_radius,
         support_z: float | None = 0.0, max_tilt: float | None = None,
         hand: PandaHand | None = None, progress: bool = False, rank: str = "quality",
         object_mass: float | None = None, density: float | None = None,
         grip_force: float = DEFAULT_GRIP_FORCE, torsion_radius: float | None = None,
         patch_radius: float = 0.0, torsion_model: str | None = None,
         hold_params: HoldParams | None = None, score_hold: bool = True,
         cache: PlanningCache | None = PLANNING_CACHE) -> PlanResult:
    """Return ranked parallel-jaw grasps on ``mesh`` planned with per-contact friction.

    Parameters
    ----------
    mesh : FrictionMesh
        Object mesh (metres) with per-face ``mu`` and ``mu_var``.
    friction : str or FrictionMode
        ``"uniform:<mu>"``, ``"estimated"`` or ``"lcb:<k>"``.
    n_samples : int
        Surface points sampled as first contacts (candidates).
    top_k : int
        Grasps returned, best first (duplicates removed).
    seed : int or None
        Seed of the sampler; equal seeds give equal results.
    n_approaches : int
        Approach directions tried about each closing axis, top-down first;
        the first collision-free one is kept.
    num_edges, contact_radius
        Ferrari-Canny parameters (see :func:`grasp_service.quality.ferrari_canny_l1`).
    support_z : float or None
        Height (m) of the support plane the object stands on (the hand may
        not reach below it); ``None`` for an object in free space.
    max_tilt : float or None
        Largest angle (rad) between the approach and straight down (world
        -z); ``None`` allows any. Near-vertical approaches keep the closing
        axis level, so the object hangs below its contacts when lifted.
    hand : PandaHand, optional
    progress : bool
        Show a progress bar on stderr (only when it is a terminal).
    rank : {"quality", "hold", "p_hold"}
        Order of the returned grasps: Ferrari-Canny quality, the hold margin
        (:mod:`grasp_service.hold`), or the probability that it is >= 1. Every
        returned grasp carries all three whatever the ranking.
    object_mass : float, optional
        kg; default: the mesh's volume times ``density``
        (:func:`grasp_service.object_mass.estimate_mass`).
    density : float, optional
        kg/m^3, for the mass when ``object_mass`` is not given (default 1000).
    grip_force : float
        Largest normal force of each finger, N.
    torsion_radius : float, optional
        The hold model's soft-finger radius ``r_c`` (m; default ``contact_radius``).
    torsion_model : {"uniform", "patch"}, optional
        ``uniform``: ``r_c`` at every contact; ``patch``: each contact's lever from the
        patch its pad gets on the mesh, ``r_c`` the full pad's
        (:mod:`grasp_service.contact_patch`). Default: ``uniform`` when
        ``torsion_radius`` is given, else ``hold_params``'s (:class:`HoldParams`'s).
    patch_radius : float
        The hold model's finger-pad half-size (m; default 0, a soft point contact);
        see :class:`grasp_service.hold.HoldParams`.
    hold_params : HoldParams, optional
        The rest of the hold model (test path, draws); its ``grip_force``,
        ``num_edges``, ``contact_radius`` and ``patch_radius`` are replaced by this
        call's.
    score_hold : bool
        False: no hold scores at all (``rank`` must be ``"quality"``).
    cache : PlanningCache or None
        Where the mesh's ray-casting scene and collision tree are kept between
        calls (keyed by the geometry's content hash; see
        :mod:`grasp_service.planning_cache`); None builds them for this call only.
        ``timing["setup"]`` is the time spent getting them.

    Raises
    ------
    InputError
        For parameters out of range, or a mesh lying below its support plane.
    """
    t_start = time.perf_counter()
    timing: dict[str, float] = {}
    mode = FrictionMode.parse(friction)
    _check_plan_args(n_samples, top_k, n_approaches)
    QualityParams(num_edges, contact_radius)
    rank = check_rank(rank)
    if not score_hold and rank != "quality":
        raise InputError(f"rank {rank!r} needs the hold scores (score_hold=True)",
                         field="rank", code="format")
    base = hold_params or HoldParams()
    if torsion_model is None:
        torsion_model = base.torsion_model if torsion_radius is None else "uniform"
    hold_params = replace(base, grip_force=grip_force,
                          num_edges=num_edges, patch_radius=patch_radius,
                          contact_radius=contact_radius if torsion_radius is None
                          else torsion_radius, torsion_model=torsion_model)
    if max_tilt is not None and not (np.isfinite(max_tilt) and 0.0 <= max_tilt <= np.pi):
        raise InputError(f"max_tilt must be an angle in [0, pi] rad or None, got {max_tilt!r}",
                         field="max_tilt", code="range")
    hand = hand or PandaHand()
    tm = mesh.mesh
    if support_z is not None:
        if not np.isfinite(support_z):
            raise InputError(f"support_z must be finite or None, got {support_z}",
                             field="support_z", code="range")
        below = support_z - tm.bounds[0, 2]
        if below > SAMPLER.support_tolerance:
            raise InputError(f"mesh reaches {below:.3f} m below the support plane z = "
                             f"{support_z:g} m; move the mesh onto the plane or plan with "
                             f"support_z=None (--support-z none)", field="support_z",
                             code="range")
    mass = (estimate_mass(mesh, object_mass=object_mass, density=density, support_z=support_z)
            if score_hold else None)
    t = time.perf_counter()
    structures = build_structures(tm, hand) if cache is None else cache.get(tm, hand)
    tm, checker = structures.mesh, structures.checker        # same geometry, built once
    timing["setup"] = time.perf_counter() - t
    rng = np.random.default_rng(seed)
    face_mu = mode.contact_mu(mesh.face_mu, mesh.face_mu_var)

    t = time.perf_counter()
    pairs = sample_antipodal_pairs(tm, face_mu, int(n_samples), rng,
                                   min_width=hand.min_width, max_width=hand.max_width)
    timing["sample"] = time.perf_counter() - t
    rejections = {k: 0 for k in REJECTION_STAGES}
    rejections.update(pairs.rejections)

    # Hand poses: origin midway between the contacts, +y from contact 1 to contact 2.
    t = time.perf_counter()
    b = len(pairs.width)
    closing = ((pairs.points[:, 1] - pairs.points[:, 0])
               / np.maximum(pairs.width, DIVISION_FLOOR)[:, None])
    R = _approach_frames(closing, int(n_approaches))                     # (b, A, 3, 3)
    poses = np.zeros(R.shape[:2] + (4, 4))
    poses[..., :3, :3] = R
    poses[..., :3, 3] = pairs.points.mean(axis=1)[:, None, :]
    poses[..., 3, 3] = 1.0
    opening = np.minimum(pairs.width + 2.0 * hand.clearance, hand.max_width)
    A = int(n_approaches)
    allowed = np.ones((b, A), dtype=bool)
    if max_tilt is not None:
        allowed = -R[..., 2, 2] >= np.cos(max_tilt) - COMPARISON_SLACK  # approach z vs world -z
    any_allowed = allowed.any(axis=1)
    rejections["approach_tilt"] = int((~any_allowed).sum())
    if support_z is not None and b:
        low = hand.lowest_point(poses.reshape(-1, 4, 4), np.repeat(opening, A)).reshape(b, A)
        above = allowed & (low >= support_z + SAMPLER.support_clearance)
    else:
        above = allowed
    any_above = above.any(axis=1)
    rejections["support_plane"] = int((any_allowed & ~any_above).sum())
    timing["approach"] = time.perf_counter() - t

    t = time.perf_counter()
    chosen = np.full(b, -1, dtype=np.int64)
    todo = np.flatnonzero(any_above)
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm
        bar = tqdm(total=len(todo), desc="collision", unit="cand", file=sys.stderr, leave=False)
    # Try approach k for every candidate still without one, k = 0, 1, ...:
    # batched per approach, and most candidates are done after the first.
    # ``near``: some approach of the candidate was free but put the palm within the margin.
    near = np.zeros(b, dtype=bool)
    for k in range(A):
        if len(todo) == 0:
            break
        cand = todo[above[todo, k]]
        if len(cand):
            hits = checker.in_collision(poses[cand, k], opening[cand])
            free = cand[~hits]
            if len(free):
                close = checker.palm_too_close(poses[free, k])
                near[free[close]] = True
                free = free[~close]
            chosen[free] = k
            if bar is not None:
                bar.update(len(free))
        todo = todo[chosen[todo] < 0]
    if bar is not None:
        bar.close()
    collision_free = chosen >= 0
    rejected = any_above & ~collision_free
    rejections["palm_margin"] = int((rejected & near).sum())
    rejections["collision"] = int((rejected & ~near).sum())
    timing["collision"] = time.perf_counter() - t

    t = time.perf_counter()
    idx = np.flatnonzero(collision_free)
    quality = ferrari_canny_l1_batch(pairs.points[idx], pairs.normals[idx], pairs.mu[idx],
                                     mesh.center, mesh.rho, num_edges=num_edges,
                                     contact_radius=contact_radius)
    failed = np.isnan(quality)
    closure = quality > 0.0
    rejections["qhull_failed"] = int(failed.sum())
    rejections["no_force_closure"] = int((~closure & ~failed).sum())
    if failed.any():
        log.warning("plan: qhull failed on the wrench hull of %d of %d candidates (joggled "
                    "and exact); they are rejected as qhull_failed", int(failed.sum()),
                    len(failed))
    idx, quality = idx[closure], quality[closure]
    timing["quality"] = time.perf_counter() - t

    t = time.perf_counter()
    var = mesh.face_mu_var[pairs.faces]
    est_mu = mesh.face_mu[pairs.faces]
    hold = p_hold = p_full = None
    t_hold = time.perf_counter()
    patch = score_hold and hold_params.torsion_model == "patch"
    # the patch model's levers and friction per candidate, computed once (NaN: not yet)
    levers = np.full((b, 2, 2), np.nan) if patch else None
    # the friction the hold model uses: the contacts' own, the pads' where computed
    hold_mu, hold_est, hold_var = ((pairs.mu.copy(), est_mu.copy(), var.copy()) if patch
                                   else (pairs.mu, est_mu, var))

    def hold_inputs(sel):
        """Return the hold model's (friction of the mode, estimated friction, its
        variance, finger levers or None) for candidates ``sel``."""
        if levers is not None:
            todo = sel[np.isnan(levers[sel, 0, 0])]
            if len(todo):
                pad = pad_model(mesh, pairs.points[todo], poses[todo, chosen[todo]],
                                hold_params, est_mu[todo], var[todo], tm=tm)
                levers[todo] = pad.finger
                hold_est[todo], hold_var[todo] = pad.mu, pad.mu_var
                hold_mu[todo] = mode.contact_mu(pad.mu, pad.mu_var)
        return (hold_mu[sel], hold_est[sel], hold_var[sel],
                None if levers is None else levers[sel])

    def score(sel, **kw):
        mu_sel, est_sel, var_sel, finger = hold_inputs(sel)
        return score_contacts(pairs.points[sel], pairs.normals[sel], mu_sel, est_sel,
                              var_sel, poses[sel, chosen[sel]], mass, hold_params,
                              finger=finger, **kw)

    if rank != "quality":  # every valid candidate is scored to be ranked
        scores = score(idx, probability=rank == "p_hold", contenders=top_k + _P_HOLD_MARGIN)
        hold, p_hold, p_full = scores.hold, scores.p_hold, scores.p_full
    t_hold = time.perf_counter() - t_hold
    order = rank_order(quality, hold, p_hold, rank)
    idx, quality = idx[order], quality[order]
    keep, duplicates = _pick_distinct(pairs.points[idx], top_k)
    rejections["duplicate"] = duplicates
    picked = idx[keep]
    kept_hold = None if hold is None else hold[order][keep]
    kept_p = None if p_hold is None else p_hold[order][keep]
    # returned grasps (past duplicates) with only the first-order p_hold get the full one
    first = None if p_full is None else np.flatnonzero(~p_full[order][keep])
    if score_hold and len(keep) and kept_hold is not None and first is not None \
            and 0 < len(first) < len(keep):
        t_kept = time.perf_counter()
        some = picked[first]
        kept_p = kept_p.copy()
        kept_p[first] = score(some).p_hold
        perm = rank_order(quality[keep], kept_hold, kept_p, rank)
        keep, kept_hold, kept_p = [keep[n] for n in perm], kept_hold[perm], kept_p[perm]
        t_hold += time.perf_counter() - t_kept
    elif first is not None and len(first):
        kept_p = None
    if score_hold and len(keep) and (kept_hold is None or kept_p is None):
        t_kept = time.perf_counter()
        scores = score(picked)
        kept_hold = scores.hold if kept_hold is None else kept_hold
        kept_p = scores.p_hold
        if rank == "p_hold":  # the full estimates may reorder them
            perm = rank_order(quality[keep], kept_hold, kept_p, rank)
            keep, kept_hold, kept_p = [keep[n] for n in perm], kept_hold[perm], kept_p[perm]
        t_hold += time.perf_counter() - t_kept
    timing["hold"] = t_hold
    grasps = []
    for n, j in enumerate(keep):
        i = idx[j]
        grasps.append(Grasp(pose=poses[i, chosen[i]].copy(), width=float(pairs.width[i]),
                            contacts=pairs.points[i].copy(), normals=pairs.normals[i].copy(),
                            contact_mu=pairs.mu[i].copy(), contact_mu_var=var[i].copy(),
                            quality=float(quality[j]), friction_mode=str(mode),
                            hold=None if kept_hold is None else float(kept_hold[n]),
                            p_hold=None if kept_p is None else float(kept_p[n])))
    # Valid grasps beyond the top-k cut are neither returned nor rejected.
    n_valid = int(len(idx) - duplicates)
    timing["rank"] = time.perf_counter() - t - t_hold
    timing["total"] = time.perf_counter() - t_start
    return PlanResult(tuple(grasps), rejections, timing, str(mode), int(n_samples),
                      pairs.n_candidates, n_valid,
                      pairs.faces[idx[keep]].reshape(-1, 2) if keep else
                      np.zeros((0, 2), dtype=np.int64), rank, mass)


def _pick_distinct(points: np.ndarray, top_k: int) -> tuple[list[int], int]:
    """Return the first ``top_k`` candidates (in order) whose contacts are not within
    ``SAMPLER.duplicate_distance`` (:mod:`grasp_service.params`) of a kept one's, and how
    many were skipped as duplicates.

    Parameters
    ----------
    points : (n, 2, 3) float
        Contact pairs, best first.
    """
    keep: list[int] = []
    duplicates = 0
    kept_pts = np.zeros((0, 2, 3))
    for j, pts in enumerate(points):
        if len(keep) >= top_k:
            break
        if len(kept_pts):
            same = np.linalg.norm(kept_pts - pts, axis=2).max(axis=1)
            swapped = np.linalg.norm(kept_pts - pts[::-1], axis=2).max(axis=1)
            if min(same.min(), swapped.min()) < SAMPLER.duplicate_distance:
                duplicates += 1
                continue
        keep.append(j)
        kept_pts = np.concatenate([kept_pts, pts[None]], axis=0)
    return keep, duplicates
