"""Uniform vs estimated vs lower-confidence-bound friction, planned side by side.

The same object, the same seed and sampler settings, three friction modes:
``uniform:<mu>`` (what a planner without a friction map does), ``estimated``
(the face mu of the map) and ``lcb:<k>`` (``mu - k sigma``, cautious where the
map is uncertain). For each mode: the ranked grasps and their qualities, and
where the contacts land on the object (the map's face mu there, and the
fraction of contacts on high- vs low-friction faces). Between modes: how many
of the top-k grasps are the same grasp (contacts within ``match_tol``).
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import InputError
from meshing.friction_mesh import FrictionMesh

from .grasp import FrictionMode
from .params import COMPARE, SAMPLER

__all__ = ["compare_modes", "match_grasps", "contact_faces", "friction_split"]


def match_grasps(contacts_a: np.ndarray, contacts_b: np.ndarray, tol: float) -> np.ndarray:
    """Return one-to-one matched index pairs of two grasp lists, shape (m, 2) int.

    Parameters
    ----------
    contacts_a : (na, 2, 3) float
    contacts_b : (nb, 2, 3) float
        Contact pairs, metres. A grasp is the same grasp when both its
        contacts lie within ``tol`` of the other's, in either order.
    tol : float
        Metres.

    Notes
    -----
    Greedy on increasing distance, so each grasp is matched at most once.
    """
    a = np.asarray(contacts_a, dtype=np.float64).reshape(-1, 2, 3)
    b = np.asarray(contacts_b, dtype=np.float64).reshape(-1, 2, 3)
    if len(a) == 0 or len(b) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    # d[i, j]: the larger contact distance under the better of the two pairings
    same = np.maximum(np.linalg.norm(a[:, None, 0] - b[None, :, 0], axis=-1),
                      np.linalg.norm(a[:, None, 1] - b[None, :, 1], axis=-1))
    swap = np.maximum(np.linalg.norm(a[:, None, 0] - b[None, :, 1], axis=-1),
                      np.linalg.norm(a[:, None, 1] - b[None, :, 0], axis=-1))
    d = np.minimum(same, swap)
    ii, jj = np.nonzero(d <= tol)
    order = np.argsort(d[ii, jj], kind="stable")
    used_a, used_b, pairs = set(), set(), []
    for i, j in zip(ii[order], jj[order], strict=True):
        if i not in used_a and j not in used_b:
            used_a.add(int(i))
            used_b.add(int(j))
            pairs.append((int(i), int(j)))
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2)


def contact_faces(mesh: FrictionMesh, points: np.ndarray, k: int = 8) -> np.ndarray:
    """Return the face nearest each point, shape (n,) int.

    Parameters
    ----------
    points : (n, 3) float
        Points on (or next to) the surface, metres.
    k : int
        Faces whose centroids are nearest are searched exactly for the closest point.
    """
    import trimesh
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0:
        return np.zeros(0, dtype=np.int64)
    m = mesh.mesh
    k = int(min(k, len(m.faces)))
    _, cand = cKDTree(m.triangles_center).query(pts, k=k)
    cand = np.asarray(cand).reshape(len(pts), k)
    tri = m.triangles[cand.ravel()]
    closest = trimesh.triangles.closest_point(tri, np.repeat(pts, k, axis=0))
    dist = np.linalg.norm(closest - np.repeat(pts, k, axis=0), axis=1).reshape(len(pts), k)
    return cand[np.arange(len(pts)), np.argmin(dist, axis=1)]


def friction_split(face_mu: np.ndarray) -> float:
    """Return the mu that splits faces into low and high friction: the midpoint of the
    5th and 95th percentiles of ``face_mu`` (F,)."""
    lo, hi = np.percentile(np.asarray(face_mu, dtype=np.float64), [5.0, 95.0])
    return float(0.5 * (lo + hi))


def _landing(mesh: FrictionMesh, faces: np.ndarray, split: float) -> dict:
    """Return where a mode's contacts land: face mu statistics and high/low fractions."""
    faces = np.asarray(faces, dtype=np.int64).ravel()
    if len(faces) == 0:
        return {"n_contacts": 0, "face_mu_mean": None, "face_mu_min": None,
                "face_mu_max": None, "high_fraction": None, "low_fraction": None,
                "face_mu_var_mean": None}
    mu = mesh.face_mu[faces]
    high = float(np.mean(mu >= split))
    return {"n_contacts": int(len(faces)), "face_mu_mean": float(mu.mean()),
            "face_mu_min": float(mu.min()), "face_mu_max": float(mu.max()),
            "face_mu_var_mean": float(mesh.face_mu_var[faces].mean()),
            "high_fraction": high, "low_fraction": 1.0 - high}


def compare_modes(mesh: FrictionMesh, *, uniform_mu: float, lcb_k: float = COMPARE.lcb_k,
                  n_samples: int = SAMPLER.n_samples, top_k: int = SAMPLER.top_k, seed: int = 0,
                  match_tol: float = COMPARE.match_tol, **plan_kwargs) -> dict:
    """Return the object planned with ``uniform:<mu>``, ``estimated`` and ``lcb:<k>``, side by side.

    Parameters
    ----------
    mesh : FrictionMesh
    uniform_mu : float
        The single friction value of the uniform baseline.
    lcb_k : float
        Standard deviations subtracted in the lower-confidence-bound mode.
    n_samples, top_k, seed
        Passed to :func:`grasp_service.planner.plan` for every mode (same seed:
        the same candidates, only the friction differs).
    match_tol : float
        Metres; two grasps with both contacts this close are the same grasp.
    **plan_kwargs
        Further planner arguments (``n_approaches``, ``num_edges``,
        ``contact_radius``, ``support_z``).

    Returns
    -------
    dict
        ``order`` (mode names), ``modes[name]`` = ``{grasps, qualities,
        rejections, timing, n_valid, landing}``, ``overlap["a|b"]`` =
        ``{matched, fraction, pairs}`` (fraction of the shorter top-k list that
        has a match), ``mu_split`` (the high/low friction threshold),
        ``high_area_fraction`` (the object's area at or above it) and the
        parameters used.

    Raises
    ------
    InputError
        For a bad ``uniform_mu`` / ``lcb_k`` / ``match_tol``, or any planner argument.
    """
    from .planner import plan

    if not isinstance(mesh, FrictionMesh):
        raise InputError(f"mesh: expected FrictionMesh, got {type(mesh).__name__}",
                         field="mesh", code="format")
    if not (isinstance(match_tol, int | float) and np.isfinite(match_tol) and match_tol > 0):
        raise InputError(f"match_tol: must be a positive distance in metres, got {match_tol!r}",
                         field="match_tol", code="range")
    modes = [FrictionMode.parse(f"uniform:{float(uniform_mu)!r}"
                                if np.isfinite(float(uniform_mu)) else "uniform:nan"),
             FrictionMode.parse("estimated"),
             FrictionMode.parse(f"lcb:{float(lcb_k)!r}" if np.isfinite(float(lcb_k))
                                else "lcb:nan")]
    split = friction_split(mesh.face_mu)
    area = mesh.mesh.area_faces
    high_area = float(area[mesh.face_mu >= split].sum() / area.sum())
    out_modes: dict[str, dict] = {}
    contacts: dict[str, np.ndarray] = {}
    for mode in modes:
        res = plan(mesh, friction=mode, n_samples=n_samples, top_k=top_k, seed=seed,
                   **plan_kwargs)
        name = str(mode)
        faces = getattr(res, "contact_faces", None)
        c = np.array([g.contacts for g in res.grasps], dtype=np.float64).reshape(-1, 2, 3)
        if faces is None or len(faces) != len(res.grasps):
            faces = contact_faces(mesh, c.reshape(-1, 3)).reshape(-1, 2)
        contacts[name] = c
        out_modes[name] = {
            "friction_mode": name,
            "grasps": [g.to_dict() for g in res.grasps],
            "qualities": [float(g.quality) for g in res.grasps],
            "best_quality": float(res.grasps[0].quality) if res.grasps else 0.0,
            "rejections": dict(res.rejections),
            "timing": {k: float(v) for k, v in res.timing.items()},
            "n_valid": int(getattr(res, "n_valid", len(res.grasps))),
            "landing": _landing(mesh, faces, split),
        }
    names = [str(m) for m in modes]
    overlap = {}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            pairs = match_grasps(contacts[a], contacts[b], match_tol)
            shorter = min(len(contacts[a]), len(contacts[b]))
            overlap[f"{a}|{b}"] = {
                "matched": int(len(pairs)),
                "fraction": float(len(pairs) / shorter) if shorter else 0.0,
                "pairs": pairs.tolist(),
            }
    return {"order": names, "modes": out_modes, "overlap": overlap, "mu_split": split,
            "high_area_fraction": high_area, "n_faces": int(mesh.n_faces),
            "params": {"uniform_mu": float(uniform_mu), "lcb_k": float(lcb_k),
                       "n_samples": int(n_samples), "top_k": int(top_k), "seed": int(seed),
                       "match_tol": float(match_tol),
                       **{k: v for k, v in plan_kwargs.items()
                          if isinstance(v, int | float | str | type(None))}}}
