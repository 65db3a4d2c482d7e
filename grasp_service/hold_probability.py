"""p_hold: the probability that a grasp holds, when each contact's friction is uncertain.

Each contact's friction is drawn from its estimate, ``mu_i ~ max(0, N(m_i, v_i))``
(``n_draws`` draws, the same standard-normal draws for every grasp, so two
grasps are compared on equal luck); ``p_hold`` is the fraction of draws with
``hold(mu) >= 1``. An LP per draw would be hundreds of LPs a grasp; two facts
about the hold LP (:mod:`grasp_service.hold`) decide almost every draw from a
handful of LPs, exactly:

1. **Monotone.** ``s(mu)`` never decreases when a contact's ``mu`` grows: the
   contact's wrench set at ``mu`` lies inside its set at any ``mu' >= mu``
   (``N + mu U_j`` is a convex combination of ``N + mu' U_j`` and of ``N``, and
   ``N`` is the mean of the opposite edges ``N + mu' U_j``, ``N - mu' U_j``), with
   the same normal force (the pad-moment columns do not depend on ``mu``). So a
   draw that is ``>=`` (both contacts) a point where the grasp holds at every
   orientation holds too, and one ``<=`` a point where it fails fails.
2. **Certified upper bounds.** The dual ``u`` of the LP solved at any point
   bounds ``s`` everywhere: ``s(mu) <= F sum_i max(0, a_i + mu_i b_i + c_i) / (-u.W)``
   (:meth:`HoldProblem.certificate`), tight at that point. A draw whose bound
   is below 1 at some orientation cannot hold.

The LPs are solved at the mean first, then at the corner of the draws opposite
to the mean's outcome, then in up to :data:`_ROUNDS` rounds at :data:`_PROBES`
undecided draws a grasp (undecided draws with no undecided draw below them,
spread along the band between "holds" and "fails"); each such LP decides its
own draw, adds a certificate and a dominance point. Draws still undecided after
the last round get one LP each, in one batch, so p_hold is the exact fraction of
draws that hold (``tests/grasp_service/test_hold_probability.py`` checks it
against one LP per draw). The rounds only save LPs: the proved bracket (draws
proved to hold, and not proved to fail) is what :func:`_p_hold_of_contenders
<grasp_service.hold_scores._p_hold_of_contenders>` bounds the rest by. (Filling
the undecided draws with the outcome of the nearest solved point instead was up
to 0.40 off, rms 0.064, with the patch finger on the generated hold-tuning
objects; the exact count costs ~0.04 s CPU more a plan ranked by p_hold at ~950 valid
candidates, ``benchmarks/bench_hold.py``.)

**Centre of mass and model error.** A robot does not know how the density is
spread inside what it picks up, so each draw also takes one of ``n_com``
centre-of-mass hypotheses (:func:`grasp_service.object_mass.com_hypotheses`: the
generic spread, or the material parts' density draws, which may also scale the
weight; draw ``d`` takes hypothesis ``d mod n_com``), and each contact's friction
variance gains the model error ``mu_model_sd ** 2``. The two facts still hold:
monotonicity at a fixed centre of mass (a point proves only the draws of its
own hypothesis), and the certificate for every hypothesis at once (the weight's
torque is linear in the offset, :meth:`HoldProblem.certificate`). The first
round solves a corner for each hypothesis; probes are taken within
hypotheses. With ``com_spread = 0`` there is one hypothesis, the uniform
centre of mass, and the computation is the one above.
"""

from __future__ import annotations

import sys

import numpy as np

from fgrasp_core.checks import InputError, check_array

from .hold import HoldParams, HoldProblem

__all__ = ["hold_probability", "first_order_p_hold", "friction_draws", "classify_draws",
           "draw_com"]

# Rounds of probe LPs, and undecided draws solved per grasp in each (see _probe_points):
# each decides many draws by certificate and dominance, leaving fewer for one LP each; on
# bench_hold's sphere 3 x 6 was as fast as 0-2 rounds or 12 probes a round.
_ROUNDS = 3
_PROBES = 6

# Certificate bounds below 1 - this are "does not hold" (LP tolerance).
_BOUND_TOL = 1e-7


def friction_draws(mu_mean: np.ndarray, mu_var: np.ndarray, n_draws: int,
                   seed: int = 0, model_sd: float = 0.0) -> np.ndarray:
    """Return friction draws ``(b, n_draws, 2)``: ``max(0, m + sqrt(v + model_sd^2) z)``,
    ``z`` shared by every grasp."""
    z = np.random.default_rng(seed).standard_normal((n_draws, 2))
    sd = np.sqrt(np.maximum(mu_var, 0.0) + float(model_sd) ** 2)
    return np.maximum(0.0, mu_mean[:, None, :] + sd[:, None, :] * z[None, :, :])


def draw_com(n_draws: int, n_com: int) -> np.ndarray:
    """Return the centre-of-mass hypothesis ``(n_draws,)`` int of each draw: ``d mod n_com``."""
    return np.arange(int(n_draws)) % max(1, int(n_com))


def classify_draws(draws, certificate, points, outcome, *, com=None, point_com=None,
                   known=None) -> tuple[np.ndarray, np.ndarray]:
    """Return which draws the LPs solved at ``points`` prove to hold, and to fail.

    Parameters
    ----------
    draws : (g, D, 2) float
    certificate : (a, b, c, den)
        Certificate terms (:meth:`HoldProblem.certificate`) of the LPs:
        ``a, b, c (g, K, n, 2)``, ``den (g, K, n)`` (``+inf``: no certificate).
    points : (g, K, 2) float
        The frictions the LPs were solved at.
    outcome : (g, K) bool
        Whether the grasp holds there (at every orientation).
    com : (D,) int, optional
        Each draw's centre-of-mass hypothesis; then ``den`` is ``(g, K, n, H)`` (at every
        hypothesis, ``HoldProblem.certificate(..., every_com=True)``) and a point
        proves by monotonicity only the draws of its own hypothesis ``point_com (g, K)``.
    known : (holds, fails), optional
        ``(g, D)`` bool each: what earlier LPs proved, for a caller that merges the
        answer into them (``holds |= h; fails = (fails | f) & ~holds``). The compiled test
        then skips a draw known to hold, and only tests a draw known to fail for holding
        (the merged result is the same; the returned ``h, f`` may lack those draws).

    Returns
    -------
    holds, fails : (g, D) bool
        ``holds``: the draw is >= (both contacts) a point that holds (monotone);
        ``fails``: a certificate bounds the draw's margin below 1 at some
        orientation, or the draw is <= a point that fails.
    """
    if "grasp_service.hold_kernels" not in sys.modules:
        # numba not loaded (only small batches solved so far): the same tests as arrays
        return _classify_in_numpy(draws, certificate, points, outcome, com, point_com)
    from .hold_kernels import classify_points

    a, bb, c, den = certificate
    g, D = draws.shape[:2]
    # a draw fails where sum_i max(0, a_i + mu_i b_i + c_i) < (1 - tol) den (den finite;
    # orientations with no certificate, repeated directions, bound nothing)
    thr = np.where(np.isfinite(den), (1.0 - _BOUND_TOL) * den, -np.inf)
    if com is None:
        thr, com, point_com = thr[..., None], np.zeros(D, dtype=np.int64), None
    if known is None:
        skip = np.zeros((g, D), dtype=np.int8)
    else:   # 2: known to hold, 1: known to fail (and not to hold)
        skip = np.where(known[0], 2, np.where(known[1], 1, 0)).astype(np.int8)
    holds, fails = classify_points(
        np.ascontiguousarray(draws, dtype=np.float64), np.ascontiguousarray(a, dtype=np.float64),
        np.ascontiguousarray(bb, dtype=np.float64), np.ascontiguousarray(c, dtype=np.float64),
        np.ascontiguousarray(thr, dtype=np.float64),
        np.ascontiguousarray(np.broadcast_to(points, (g,) + np.shape(points)[1:]),
                             dtype=np.float64),
        np.ascontiguousarray(np.broadcast_to(outcome, np.shape(thr)[:2]), dtype=np.bool_),
        np.ascontiguousarray(com, dtype=np.int64),
        np.zeros(np.shape(thr)[:2], dtype=np.int64) if point_com is None else
        np.ascontiguousarray(np.broadcast_to(point_com, np.shape(thr)[:2]), dtype=np.int64),
        point_com is not None, skip)
    return holds, fails & ~holds


def _classify_in_numpy(draws, certificate, points, outcome, com, point_com):
    """:func:`classify_draws` as array operations (the compiled loop's tests, bit for bit;
    used until :mod:`grasp_service.hold_kernels` is loaded, see
    :data:`grasp_service.hold_simplex.COMPILED_FROM`)."""
    a, bb, c, den = certificate
    # orientations with no certificate anywhere (repeated directions) bound nothing
    finite = np.isfinite(den)
    cols = np.flatnonzero(finite.reshape(finite.shape[:3] + (-1,)).any(axis=(0, 1, 3)))
    a, bb, c, den = a[:, :, cols], bb[:, :, cols], c[:, :, cols], den[:, :, cols]
    # a draw fails where sum_i max(0, a_i + mu_i b_i + c_i) < (1 - tol) den (den finite)
    thr = np.where(np.isfinite(den), (1.0 - _BOUND_TOL) * den, -np.inf)
    fails = np.zeros(draws.shape[:2], dtype=bool)
    for k in range(den.shape[1]):
        if com is None:
            t = thr[:, None, k]                                               # (g, 1, n)
        else:
            t = np.swapaxes(thr[:, k], 1, 2)[:, com]                          # (g, D, n)
        terms = np.maximum(0.0, a[:, None, k, :, 0] + draws[:, :, None, 0] * bb[:, None, k, :, 0]
                           + c[:, None, k, :, 0])
        terms += np.maximum(0.0, a[:, None, k, :, 1] + draws[:, :, None, 1] * bb[:, None, k, :, 1]
                            + c[:, None, k, :, 1])
        fails |= np.any(terms < t, axis=2)
    above = np.all(draws[:, :, None, :] >= points[:, None, :, :], axis=-1)   # (g, D, K)
    below = np.all(draws[:, :, None, :] <= points[:, None, :, :], axis=-1)
    if com is not None:
        same = com[None, :, None] == np.asarray(point_com)[:, None, :]
        above &= same
        below &= same
    holds = np.any(above & outcome[:, None, :], axis=2)
    fails |= np.any(below & ~outcome[:, None, :], axis=2)
    return holds, fails & ~holds


def first_order_p_hold(problem: HoldProblem, s: np.ndarray, u: np.ndarray, mu_mean,
                       mu_var) -> np.ndarray:
    """Return a first-order estimate of p_hold ``(b,)`` from the LPs at the mean alone.

    At the limiting orientation the dual's bound gives ``d hold / d mu_i`` (``F b_i /
    (-u . W)`` where the contact's term is active), so ``hold(mu)`` is roughly
    normal with that spread and ``p = Phi((hold - 1) / sd)``; at a centre-of-mass
    hypothesis the same bound, with its own denominator, stands for the margin, and
    ``p`` is the mean over the hypotheses. A cheap ranking of candidates, not the
    answer: it ignores the bends of ``hold(mu)``.
    """
    from scipy.special import ndtr

    m = np.asarray(mu_mean, dtype=np.float64)
    sd = np.sqrt(np.maximum(np.asarray(mu_var, dtype=np.float64), 0.0)
                 + problem.params.mu_model_sd ** 2)
    a, bb, c, den = problem.certificate(u, np.arange(problem.b), every_com=True)
    o = np.argmin(s, axis=1)
    rows = np.arange(problem.b)
    a, bb, c, den = a[rows, o], bb[rows, o], c[rows, o], den[rows, o]     # den (b, H)
    active = a + m * bb + c > 0
    num = np.sum(np.maximum(0.0, a + m * bb + c), axis=1)                # (b,)
    with np.errstate(divide="ignore", invalid="ignore"):
        # no certificate (an LP with no dual): the margin solved, at every hypothesis
        hold = np.where(np.isfinite(den), num[:, None] / den, s[rows, o][:, None])  # (b, H)
        grad = np.where(active[:, None, :] & np.isfinite(den)[..., None],
                        bb[:, None, :] / den[..., None], 0.0)             # (b, H, 2)
        spread = np.sqrt(np.sum((grad * sd[:, None, :]) ** 2, axis=2))
        z = (hold - 1.0) / spread
    p = np.where(spread > 1e-12, ndtr(z), (hold >= 1.0).astype(np.float64))
    return p.mean(axis=1)


def hold_probability(problem: HoldProblem, mu_mean, mu_var, *,
                     at_mean: tuple[np.ndarray, np.ndarray] | None = None,
                     params: HoldParams | None = None, rounds: int | None = None,
                     bounds: bool = False, estimate: bool = True, draws=None):
    """Return ``p_hold (b,)``, the probability that each grasp of ``problem`` holds.

    Parameters
    ----------
    problem : HoldProblem
    mu_mean, mu_var : (b, 2) float
        Estimated friction and its variance at each contact.
    at_mean : (s, u), optional
        :meth:`HoldProblem.solve` already evaluated at ``mu_mean`` (reused).
    params : HoldParams, optional
        ``n_draws`` and ``seed``; default the problem's.
    rounds : int, optional
        Rounds of probe LPs (default :data:`_ROUNDS`; 0: the mean and one corner only).
    bounds : bool
        Also return the proved bracket ``lo, hi (b,)``: the fractions of draws
        proved to hold, and not proved to fail.
    estimate : bool
        With ``bounds``: False skips the estimate of the undecided draws (``p`` is
        None), for a caller that needs only the bracket.
    draws : (b, n_draws, 2) float, optional
        :func:`friction_draws` of ``mu_mean, mu_var`` and ``params``, when the caller has
        them (rows of a larger batch's: the same values).

    Returns
    -------
    p : (b,) float
        or ``(p, lo, hi)`` with ``bounds``.
    """
    params = params or problem.params
    b = problem.b
    m = check_array(mu_mean, "mu_mean", (b, 2), allow_empty=True)
    v = check_array(mu_var, "mu_var", (b, 2), allow_empty=True)
    rounds = _ROUNDS if rounds is None else int(rounds)
    if b == 0:
        return (np.zeros(0),) * 3 if bounds else np.zeros(0)
    if m.min() < 0 or v.min() < 0:
        raise InputError("mu_mean and mu_var must be >= 0", field="mu_var", code="range")
    draws = friction_draws(m, v, params.n_draws, params.seed, params.mu_model_sd) \
        if draws is None else check_array(draws, "draws", (b, params.n_draws, 2))  # (b, D, 2)
    H = len(problem.com_offsets)
    com = draw_com(params.n_draws, H)                                  # (D,)
    # the LP at the mean is solved at the uniform centre of mass: one of the hypotheses
    # only when it is the only one (com_spread 0)
    mean_com = 0 if H == 1 and not np.any(problem.com_offsets) \
        and np.all(problem.com_scale == 1.0) else -1
    s, u = at_mean if at_mean is not None else problem.solve(m)
    every = np.arange(b)
    ev = _Evidence(draws, com)
    order = order_of = None
    mean_holds = s.min(axis=1) >= 1.0
    a, bb, c, den = problem.certificate(u, every, every_com=True)
    ev.add(every, m[:, None, :], s.min(axis=1)[:, None],
           (a[:, None], bb[:, None], c[:, None], den[:, None]), np.full((b, 1), mean_com))
    for r in range(rounds + 1):
        todo = np.flatnonzero(ev.open.any(axis=1))
        if not len(todo):
            break
        if r == 0:
            # per hypothesis, the corner of its draws opposite the mean's outcome: when the
            # grasp fails at the largest draws (holds at the smallest), it fails (holds)
            # at every draw of that hypothesis
            # (draw_com: the draws of hypothesis h are h, h + H, ...; a strided view, no copy)
            d = draws[todo]
            lo = np.stack([d[:, h::H].min(axis=1) for h in range(H)], axis=1)
            hi = np.stack([d[:, h::H].max(axis=1) for h in range(H)], axis=1)
            pts = np.where(mean_holds[todo, None, None], lo, hi)        # (t, H, 2)
            pcom = np.broadcast_to(np.arange(H), (len(todo), H))
        elif "grasp_service.hold_kernels" in sys.modules:   # the same picks, no (t, D, D)
            from .hold_kernels import minimal_draws

            dt, op = draws[todo], ev.open[todo]
            pick = _probe_points(dt, op, None, com, minimal=minimal_draws(
                np.ascontiguousarray(dt), np.ascontiguousarray(op),
                np.ascontiguousarray(com, dtype=np.int64)))
            pts = draws[todo[:, None], pick]
            pcom = com[pick]
        else:
            if order is None:  # the draws' partial order, once: [g, i, j] = draw j <= draw i
                order_of = np.full(b, -1)
                order_of[todo] = np.arange(len(todo))
                dt = draws[todo]  # (two comparisons: np.all over an axis of 2 was 10x slower)
                order = ((dt[:, None, :, 0] <= dt[:, :, None, 0])
                         & (dt[:, None, :, 1] <= dt[:, :, None, 1]))
                order &= (com[:, None] == com[None, :])[None]
            pick = _probe_points(draws[todo], ev.open[todo], order[order_of[todo]], com)
            pts = draws[todo[:, None], pick]
            pcom = com[pick]
        t, K = pts.shape[:2]
        gi = np.repeat(todo, K)
        s_k, u_k = problem.solve(pts.reshape(-1, 2), gi, pcom.reshape(-1))
        a, bb, c, den = problem.certificate(u_k, gi, every_com=True)
        n = den.shape[1]
        ev.add(todo, pts, s_k.min(axis=1).reshape(t, K),
               (a.reshape(t, K, n, 2), bb.reshape(t, K, n, 2), c.reshape(t, K, n, 2),
                den.reshape(t, K, n, H)), np.asarray(pcom).reshape(t, K))
    lo = ev.holds.sum(axis=1) / params.n_draws
    hi = (~ev.fails).sum(axis=1) / params.n_draws
    if bounds and not estimate:
        return None, lo, hi
    p = lo + _open_draws_that_hold(problem, ev) / params.n_draws
    return (p, lo, hi) if bounds else p


def _open_draws_that_hold(problem: HoldProblem, ev: _Evidence) -> np.ndarray:
    """Return per grasp ``(b,)`` how many of its still undecided draws hold: one LP at
    each (its own centre-of-mass hypothesis), all in one batch, so p_hold is the exact
    fraction of draws that hold."""
    grasps, draw = np.nonzero(ev.open)
    out = np.zeros(problem.b)
    if len(grasps):
        s, _ = problem.solve(ev.draws[grasps, draw], grasps, ev.com[draw])
        np.add.at(out, grasps, s.min(axis=1) >= 1.0)
    return out


class _Evidence:
    """What the LPs solved so far prove about each draw, updated as LPs are added."""

    def __init__(self, draws: np.ndarray, com: np.ndarray):
        self.draws = draws
        self.com = com
        b, D = draws.shape[:2]
        self.holds = np.zeros((b, D), dtype=bool)
        self.fails = np.zeros((b, D), dtype=bool)

    @property
    def open(self) -> np.ndarray:
        """(b, D) bool: draws neither proved to hold nor to fail."""
        return ~(self.holds | self.fails)

    def add(self, grasps, pts, margin, cert, pcom) -> None:
        """Record LPs of ``grasps (t,)`` at ``pts (t, K, 2)`` and centre-of-mass hypotheses
        ``pcom (t, K)`` with margins ``margin (t, K)`` (min over orientations) and
        certificate terms ``(a, b, c (t, K, n, 2), den (t, K, n, H))``."""
        h, f = classify_draws(self.draws[grasps], cert, pts, margin >= 1.0, com=self.com,
                              point_com=pcom, known=(self.holds[grasps], self.fails[grasps]))
        self.holds[grasps] |= h
        self.fails[grasps] |= f
        self.fails &= ~self.holds


def _probe_points(draws, open_, below, com, minimal=None) -> np.ndarray:
    """Return the ``(t, K)`` indices of the draws to solve next, for grasps with undecided
    draws: :data:`_PROBES` (at least one per centre-of-mass hypothesis) undecided draws
    with no undecided draw of their hypothesis below them (both contacts), spread over
    the hypotheses and, within one, along the band between "holds" and "fails" by
    ``mu_1 - mu_2``. If one holds, so does every draw of its hypothesis above it; if it
    fails, every draw below it fails and its certificate is tight on the band.
    ``below (t, D, D)``: ``[g, i, j]``, draw ``j`` <= draw ``i`` (both contacts, same
    hypothesis), computed once per call of :func:`hold_probability`; ``com (D,)``;
    ``minimal (t, D)``: the candidates when already known
    (:func:`grasp_service.hold_kernels.minimal_draws`; ``below`` is then not used)."""
    if minimal is None:
        below = below & open_[:, None, :]
        np.einsum("gii->gi", below)[...] = False
        minimal = open_ & ~below.any(axis=2)
    spread = draws[..., 0] - draws[..., 1]
    key = com[None, :] * (2.0 * np.abs(spread).max() + 1.0) + spread
    along = np.where(minimal, key, np.inf)
    order = np.argsort(along, axis=1, kind="stable")
    count = np.maximum(minimal.sum(axis=1), 1)
    n_probe = max(_PROBES, int(com.max()) + 1)
    q = (np.arange(n_probe) + 0.5) / n_probe
    rank = np.minimum((q[None, :] * count[:, None]).astype(np.int64), count[:, None] - 1)
    return np.take_along_axis(order, rank, axis=1)
