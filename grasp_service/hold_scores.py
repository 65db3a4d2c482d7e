"""Hold and p_hold for grasps: scoring, ranking, and the sentence a reply carries.

``score_contacts`` is the batched core the planner calls; ``score_grasps``
scores grasps planned elsewhere (looking their contacts' friction up on the
mesh); ``rank_order`` orders candidates by ``quality``, ``hold`` or
``p_hold``; ``hold_summary`` says whether any returned grasp is predicted to
hold.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from fgrasp_core.checks import InputError
from meshing.friction_mesh import FrictionMesh

from .grasp import FrictionMode, Grasp
from .hold import STAGES, HoldParams, HoldProblem
from .hold_probability import (
    classify_draws,
    draw_com,
    first_order_p_hold,
    friction_draws,
    hold_probability,
)
from .object_mass import MassEstimate, com_hypotheses, estimate_mass

__all__ = ["RANKINGS", "P_HOLD_PREDICTS", "HoldScores", "PadModel", "check_rank",
           "score_contacts", "score_grasps", "patch_levers", "pad_model", "rank_order",
           "hold_summary"]

#: What a plan may be ranked by.
RANKINGS = ("quality", "hold", "p_hold")


def check_rank(rank: str) -> str:
    """Return ``rank`` if it is one of :data:`RANKINGS`, else raise InputError."""
    if rank not in RANKINGS:
        raise InputError(f"rank: expected one of {', '.join(RANKINGS)}, got {rank!r}",
                         field="rank", code="format")
    return rank


@dataclass(frozen=True, eq=False)
class HoldScores:
    """Hold scores of a batch of grasps.

    Attributes
    ----------
    hold : (b,) float
        Margin with the friction mode's contact friction.
    p_hold : (b,) float or None
        Probability of ``hold >= 1`` under the estimated friction (None: not computed).
    stage : (b,) int
        Index into :data:`grasp_service.hold.STAGES` of the limiting orientation.
    p_full : (b,) bool or None
        Which ``p_hold`` are the full estimate (the others, ranked by ``contenders``,
        are first-order; None: all are full or none computed).
    """

    hold: np.ndarray
    p_hold: np.ndarray | None
    stage: np.ndarray
    p_full: np.ndarray | None = None

    def stage_names(self) -> list[str]:
        return [STAGES[i] for i in self.stage]


# p_hold margin within which the branch and bound of _p_hold_of_contenders treats two grasps
# as tied: 2/256 = two draws, below the draws' sampling error (0.01 at p = 0.97, 0.03 at
# p = 0.8, n_draws 256). Without it a plan with many grasps near p_hold 1 under the
# centre-of-mass spread computed the full estimate of 135 of 190 grasps (0.6 -> 4.4 s).
_RANK_TOL = 2.0 / 256
# Batches of full estimates after the first and the refinement: with many grasps of similar
# p_hold (a wide friction or centre-of-mass spread) the bound prunes few of them, and every
# batch costs about one more full estimate per grasp. Past the cap the ranking of the rest is
# by their bound-clipped first-order estimate; a returned grasp still gets the full one
# (the planner re-scores any it returns without).
_EXTRA_BATCHES = 2


def score_contacts(points, normals, mu, mu_mean, mu_var, world_from_gripper,
                   mass: MassEstimate, params: HoldParams, *, probability: bool = True,
                   contenders: int | None = None, finger=None) -> HoldScores:
    """Return hold (and p_hold) of grasps given as arrays.

    Parameters
    ----------
    points, normals : (b, 2, 3) float
    mu : (b, 2) float
        Contact friction of the friction mode (the hold margin's).
    mu_mean, mu_var : (b, 2) float
        The estimate's friction and variance at the contacts (p_hold's).
    world_from_gripper : (b, 4, 4) float
    mass : MassEstimate
    params : HoldParams
    probability : bool
        Also compute p_hold.
    contenders : int, optional
        To rank by p_hold: only grasps that can be among the best ``contenders``
        by (p_hold, hold) get the full estimate (see :func:`_p_hold_of_contenders`);
        the others keep the first-order one (``p_full`` False).
    finger : (b, 2, 2) float, optional
        Per-contact torsion lever and pad half-size (m, :func:`patch_levers`); default
        ``params.contact_radius`` and ``params.patch_radius`` for every contact.
    """
    offsets, scale = com_hypotheses(mass, params)
    prob = HoldProblem(points, normals, world_from_gripper, mass.com, mass.mass, params,
                       com_offsets=offsets, com_scale=scale,
                       torsion_radii=None if finger is None else finger[..., 0],
                       patch_radii=None if finger is None else finger[..., 1])
    mu = np.asarray(mu, dtype=np.float64).reshape(prob.b, 2)
    mu_mean = np.asarray(mu_mean, dtype=np.float64).reshape(prob.b, 2)
    s, u = prob.solve(mu)
    worst = np.argmin(s, axis=1) if prob.b else np.zeros(0, dtype=np.int64)
    hold = s[np.arange(prob.b), worst] if prob.b else np.zeros(0)
    p = full = None
    if probability and prob.b:
        s_m, u_m = (s, u) if np.array_equal(mu, mu_mean) else prob.solve(mu_mean)
        if contenders is None or prob.b <= contenders:
            p = hold_probability(prob, mu_mean, mu_var, at_mean=(s_m, u_m))
        else:
            p, full = _p_hold_of_contenders(prob, s_m, u_m, mu_mean, np.asarray(mu_var),
                                            hold, contenders)
    elif probability:
        p = np.zeros(0)
    return HoldScores(hold, p, prob.stage[worst] if prob.b else np.zeros(0, dtype=np.int64),
                      full)


def _p_hold_of_contenders(prob: HoldProblem, s_m, u_m, mu_mean, mu_var, hold,
                          contenders: int) -> tuple[np.ndarray, np.ndarray]:
    """Return p_hold ``(b,)`` and which are full estimates, for ranking by (p_hold, hold).

    Branch and bound: each grasp's p_hold is at most ``hi``, the fraction of its
    draws that the LP at the mean does not prove to fail (the certificate of its
    limiting orientation at every centre-of-mass hypothesis, and monotonicity; no
    new LP). The best ``contenders`` by the first-order estimate get the full one;
    then, once, ``hi`` of every grasp still in the race is tightened to the bracket
    of the LPs at the mean and at one corner per centre-of-mass hypothesis; then
    every grasp whose ``hi`` beats the ``contenders``-th best full p_hold by more
    than :data:`_RANK_TOL` gets it too (best first-order first, ``contenders`` at a
    time), until none does or :data:`_EXTRA_BATCHES` more batches are done. A full
    estimate lies in ``[0, hi]``, so a grasp left with the first-order estimate
    cannot beat the ``contenders``-th best by more than :data:`_RANK_TOL` (a tie
    within the draws' own sampling error) unless the cap stopped the search; the
    rest keep their first-order estimates clipped to ``hi``.
    """
    b = prob.b
    p = first_order_p_hold(prob, s_m, u_m, mu_mean, mu_var)
    params = prob.params
    draws = friction_draws(mu_mean, mu_var, params.n_draws, params.seed, params.mu_model_sd)
    # the certificate of each grasp's limiting orientation at the mean (one orientation:
    # a weaker bound than all of them, as valid, and five times cheaper), at every
    # centre-of-mass hypothesis; the mean's point proves by monotonicity only with one
    # hypothesis, the uniform centre of mass itself
    every = np.arange(b)
    worst = np.argmin(s_m, axis=1)
    a, bb, c, den = (t[every, worst][:, None, None]
                     for t in prob.certificate(u_m, every, every_com=True))
    H = len(prob.com_offsets)
    mean_com = 0 if H == 1 and not np.any(prob.com_offsets) \
        and np.all(prob.com_scale == 1.0) else -1
    _, fails = classify_draws(draws, (a, bb, c, den), mu_mean[:, None, :],
                              (s_m.min(axis=1) >= 1.0)[:, None],
                              com=draw_com(params.n_draws, H),
                              point_com=np.full((b, 1), mean_com))
    hi = (~fails).sum(axis=1) / prob.params.n_draws
    full = np.zeros(b, dtype=bool)
    refined = False
    sel = np.lexsort((-hold, -p))[:contenders]
    for _ in range(1 + _EXTRA_BATCHES):
        if not len(sel):
            break
        p[sel] = hold_probability(prob.subset(sel), mu_mean[sel], mu_var[sel],
                                  at_mean=(s_m[sel], u_m[sel]), draws=draws[sel])
        full[sel] = True
        done = np.flatnonzero(full)
        kth = done[np.lexsort((-hold[done], -p[done]))[:contenders]][-1]
        if full.sum() < contenders:
            break
        can = ~full & (hi > p[kth] + _RANK_TOL)
        if can.any() and not refined:
            # once: every remaining contender's proved bracket from the mean and one corner
            # per centre-of-mass hypothesis (no probes), which tightens hi
            cand = np.flatnonzero(can)
            _, _, hi0 = hold_probability(prob.subset(cand), mu_mean[cand], mu_var[cand],
                                         at_mean=(s_m[cand], u_m[cand]), rounds=0,
                                         bounds=True, estimate=False, draws=draws[cand])
            hi[cand] = np.minimum(hi[cand], hi0)
            refined = True
            can = ~full & (hi > p[kth] + _RANK_TOL)
        cand = np.flatnonzero(can)
        sel = cand[np.lexsort((-hold[cand], -p[cand]))][:contenders]
    # past the cap, a grasp keeps its first-order estimate, never above its proved bound
    p = np.where(full, p, np.minimum(p, hi))
    return p, full


def score_grasps(mesh: FrictionMesh, grasps, *, friction: str | FrictionMode | None = None,
                 object_mass: float | None = None, density: float | None = None,
                 support_z: float | None = 0.0, params: HoldParams | None = None
                 ) -> tuple[list[Grasp], MassEstimate]:
    """Return the grasps with ``hold`` and ``p_hold`` set, and the mass used.

    Each contact's estimated friction and variance are those of the mesh face
    nearest to it; the hold margin uses the grasp's own friction mode (or
    ``friction`` when given) on them.

    Parameters
    ----------
    mesh : FrictionMesh
    grasps : sequence of Grasp
        At least one.
    friction : str or FrictionMode, optional
    object_mass, density, support_z
        See :func:`grasp_service.object_mass.estimate_mass`.
    params : HoldParams, optional
        Default :class:`HoldParams()`.

    Raises
    ------
    InputError
        No grasps, a bad friction mode, mass or density.
    """
    params = params or HoldParams()
    grasps = list(grasps)
    if not grasps:
        raise InputError("grasps: the list is empty; give at least one grasp",
                         field="grasps", code="empty")
    mass = estimate_mass(mesh, object_mass=object_mass, density=density, support_z=support_z)
    modes = [FrictionMode.parse(friction if friction is not None else
                                (g.friction_mode or "estimated")) for g in grasps]
    points = np.stack([g.contacts for g in grasps])
    faces = _nearest_faces(mesh, points.reshape(-1, 3)).reshape(-1, 2)
    mean, var = mesh.face_mu[faces], mesh.face_mu_var[faces]
    poses = np.stack([g.pose for g in grasps])
    pad = pad_model(mesh, points, poses, params, mean, var)
    if pad is not None:
        mean, var = pad.mu, pad.mu_var
    mu = np.stack([md.contact_mu(mean[i], var[i]) for i, md in enumerate(modes)])
    scores = score_contacts(points, np.stack([g.normals for g in grasps]), mu, mean, var,
                            poses, mass, params, finger=None if pad is None else pad.finger)
    out = [replace(g, hold=float(scores.hold[i]), p_hold=float(scores.p_hold[i]))
           for i, g in enumerate(grasps)]
    return out, mass


def patch_levers(tm, points, world_from_gripper, params: HoldParams) -> np.ndarray | None:
    """Return each contact's torsion lever and pad half-size ``(b, 2, 2)`` (m) of
    ``params``'s torsion model on the mesh ``tm`` (a ``trimesh.Trimesh``), or None for the
    uniform model."""
    if params.torsion_model != "patch":
        return None
    from .contact_patch import patch_scales

    rho = patch_scales(tm, points, world_from_gripper, params.patch_params())
    return _levers(rho, params)


def _levers(rho: np.ndarray, params: HoldParams) -> np.ndarray:
    """Return the torsion lever and pad half-size ``(b, 2, 2)`` of patch scales ``rho``."""
    from .contact_patch import torsion_levers

    lever = torsion_levers(None, None, None, params.contact_radius, params.patch_params(),
                           scales=rho)
    return np.stack([lever, params.patch_radius * rho], axis=-1)


@dataclass(frozen=True)
class PadModel:
    """What the patch model gives each contact of ``b`` grasps.

    Attributes
    ----------
    finger : (b, 2, 2) float
        Torsion lever and pad half-size (m), as :func:`patch_levers`.
    mu, mu_var : (b, 2) float
        The friction and its variance the hold model uses: the pad's
        (:func:`grasp_service.contact_patch.pad_friction`) with ``pad_friction``, else
        the contacts' own.
    """

    finger: np.ndarray
    mu: np.ndarray
    mu_var: np.ndarray


def pad_model(mesh: FrictionMesh, points, world_from_gripper, params: HoldParams,
              mu, mu_var, tm=None) -> PadModel | None:
    """Return the patch model's levers and friction for contacts ``points (b, 2, 3)`` at
    poses ``(b, 4, 4)`` with own friction ``mu, mu_var (b, 2)``, from one cast of the pads'
    rays (on ``tm``, a ``trimesh.Trimesh`` of the mesh's geometry and face order, such as
    the planner's cached one; default ``mesh.mesh``); None for the uniform model."""
    if params.torsion_model != "patch":
        return None
    from .contact_patch import pad_friction, pad_patches

    rho, hit, support = pad_patches(mesh.mesh if tm is None else tm, points,
                                    world_from_gripper, params.patch_params())
    mu = np.asarray(mu, dtype=np.float64)
    mu_var = np.asarray(mu_var, dtype=np.float64)
    if params.pad_friction:
        mu, mu_var = pad_friction(mesh.face_mu, mesh.face_mu_var, hit, support, mu, mu_var)
    return PadModel(_levers(rho, params), mu, mu_var)


def _nearest_faces(mesh: FrictionMesh, points: np.ndarray, k: int = 8) -> np.ndarray:
    """Return the index of the face nearest to each point ``(n, 3)``: the closest of the
    ``k`` faces whose centroids are nearest."""
    from scipy.spatial import cKDTree
    from trimesh.triangles import closest_point

    tm = mesh.mesh
    k = min(k, len(tm.faces))
    _, cand = cKDTree(tm.triangles_center).query(points, k=k)
    cand = np.asarray(cand).reshape(len(points), k)
    tri = tm.triangles[cand.ravel()]
    near = closest_point(tri, np.repeat(points, k, axis=0)).reshape(len(points), k, 3)
    d = np.linalg.norm(near - points[:, None, :], axis=-1)
    return cand[np.arange(len(points)), np.argmin(d, axis=1)]


def rank_order(quality: np.ndarray, hold: np.ndarray | None, p_hold: np.ndarray | None,
               rank: str) -> np.ndarray:
    """Return the order (best first) of candidates under ``rank``.

    ``quality``: by Ferrari-Canny; ``hold``: by hold, ties by quality;
    ``p_hold``: by p_hold, ties by hold, then quality.
    """
    q = -np.asarray(quality, dtype=np.float64)
    if rank == "quality":
        return np.argsort(q, kind="stable")
    if rank == "hold":
        return np.lexsort((q, -np.asarray(hold)))
    return np.lexsort((q, -np.asarray(hold), -np.asarray(p_hold)))


#: p_hold at or above which a grasp is counted as predicted to hold (ranked by p_hold,
#: quality or given grasps); ranked by hold, ``hold >= 1`` is the criterion.
P_HOLD_PREDICTS = 0.5


def hold_summary(grasps, rank: str) -> dict:
    """Return the ``hold_summary`` of a plan reply: counts, a flag and a sentence.

    A grasp is *predicted to hold* when ``p_hold >= 0.5`` (:data:`P_HOLD_PREDICTS`),
    or, ranked by ``hold`` (or when no p_hold was computed), when ``hold >= 1``.
    ``none_predicted_to_hold`` is true when grasps were returned and none is;
    ``warning`` then carries the sentence (else None), which ``fgrasp plan`` and
    ``fgrasp grasp`` also print on stderr.

    Returns
    -------
    dict
        ``rank``, ``criterion``, ``predicted_to_hold`` (count), ``hold_at_mean``
        (count of ``hold >= 1``), ``best_hold``, ``best_p_hold``,
        ``none_predicted_to_hold``, ``warning``, ``message``.
    """
    holds = [g.hold for g in grasps if g.hold is not None]
    probs = [g.p_hold for g in grasps if g.p_hold is not None]
    n_mean = int(sum(h >= 1.0 for h in holds))
    by_p = rank != "hold" and len(probs) == len(grasps) and bool(grasps)
    criterion = f"p_hold >= {P_HOLD_PREDICTS:g}" if by_p else "hold >= 1"
    n_hold = int(sum(p >= P_HOLD_PREDICTS for p in probs)) if by_p else n_mean
    best_h = max(holds) if holds else None
    best_p = max(probs) if probs else None
    none = bool(grasps) and bool(holds) and n_hold == 0
    warning = None
    if not grasps:
        message = "no grasp to score"
    elif not holds:
        message = f"{len(grasps)} grasps; no hold scores computed"
    elif none:
        best = (f"the best carries {best_h:.2f} times the weight at the mean friction"
                + (f", and the likeliest holds with probability {best_p:.2f}"
                   if best_p is not None else ""))
        why = ("the grip cannot resist the object's weight and torque here" if n_mean == 0
               else f"{n_mean} would hold at the mean friction, but none is likely to "
                    f"under the uncertainty of the friction and of the centre of mass")
        message = warning = (f"none of the {len(grasps)} grasps is predicted to hold "
                             f"({criterion}): {best}; {why}")
    else:
        message = f"{n_hold} of {len(grasps)} grasps predicted to hold ({criterion})"
    return {"rank": rank, "criterion": criterion, "predicted_to_hold": n_hold,
            "hold_at_mean": n_mean, "best_hold": best_h, "best_p_hold": best_p,
            "none_predicted_to_hold": none, "warning": warning, "message": message}
