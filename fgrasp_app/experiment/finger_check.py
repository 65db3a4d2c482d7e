"""The simulated finger against the hold model's: torsion and tilt, on generated objects.

Two families of generated objects (not the library's, so no parameter is chosen
on an object the study scores), each grasped top-down and put through the
rotate-and-hold trial in pybullet:

- **torsion**: a uniform bar, grasped across at growing distances ``d`` from its
  centre of mass: the weight's torque ``m g d`` about the grasp axis is resisted
  by the contacts' torsional friction alone;
- **tilt**: a square tub with 5 mm walls, pinched across one wall at its rim
  (as a hand takes a mug), made heavier and heavier: the weight's moment about
  the contact's tangent axis (the centre of mass lies 3 cm inside the wall)
  must be carried by two contacts 5 mm apart.

For each, the trial's critical value (the midpoint between the last holding and
the first failing one) is compared with the model's, whose centre of mass is
the object's true one here, so they differ only by the contact model. Then the
two finger parameters of the hold model are fitted to the simulator's finger:
the soft-finger radius ``r_c`` so the model's critical torsion offset matches,
and the pad half-size ``patch_radius`` so its critical tub mass matches.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from grasp_service.grasp import Grasp
from grasp_service.hold import HoldParams, hold_margin

__all__ = ["finger_check", "bar_object", "tub_object", "top_down_grasp"]

_BAR = (0.12, 0.011, 0.015)        # bar half extents, m (the hammer shaft's cross-section)
_BAR_MASS = 0.4                    # kg
_OFFSETS = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08)
_TUB = (0.035, 0.005, 0.08)        # outer half-width, wall, height (m)
_TUB_MASSES = (0.1, 0.2, 0.4, 0.8, 1.2, 1.6, 2.0)
_TUB_MU = 0.6
_DOWN = np.array([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])   # +y closes, +z down


def _spec(name: str, mu: float, mass: float, boxes) -> dict:
    return {"format": "fgrasp-object-simple/1", "name": name, "title": name.replace("_", " "),
            "description": "Generated for the finger check: one material, uniform density.",
            "rest": {"xy": [0.5, 0.0], "yaw_deg": 0.0},
            "parts": [{"name": "body", "material": "test material", "rgb": [0.6, 0.6, 0.6],
                       "mu": float(mu), "mu_source": "chosen for the check",
                       "mass": float(mass), "mass_source": "chosen for the check",
                       "shapes": [{"type": "box", "half_extents": list(h), "position": list(c)}
                                  for h, c in boxes]}]}


def bar_object(mu: float) -> dict:
    """Return the object file (as a dict) of the uniform bar with friction ``mu``."""
    hx, hy, hz = _BAR
    return _spec(f"finger_bar_{mu:g}", mu, _BAR_MASS, [((hx, hy, hz), (0.0, 0.0, hz))])


def _tub_boxes():
    w, t, h = _TUB
    return [((w, w, t / 2), (0.0, 0.0, t / 2)),                       # base
            ((w, t / 2, h / 2), (0.0, w - t / 2, h / 2)),             # +y wall (grasped)
            ((w, t / 2, h / 2), (0.0, -w + t / 2, h / 2)),
            ((t / 2, w - t, h / 2), (w - t / 2, 0.0, h / 2)),
            ((t / 2, w - t, h / 2), (-w + t / 2, 0.0, h / 2))]


def tub_object(mass: float) -> dict:
    """Return the object file of the square tub of ``mass`` kg."""
    return _spec(f"finger_tub_{mass:g}", _TUB_MU, mass, _tub_boxes())


def _tub_com() -> np.ndarray:
    boxes = _tub_boxes()
    vol = np.array([8 * np.prod(h) for h, _ in boxes])
    return (vol[:, None] * np.array([c for _, c in boxes])).sum(axis=0) / vol.sum()


def top_down_grasp(world_from_object, center, width: float, mu: float) -> Grasp:
    """Return a top-down grasp closing along the object's +y at ``center`` (object frame)."""
    T = np.eye(4)
    T[:3, :3] = _DOWN
    T[:3, 3] = center
    R = world_from_object[:3, :3]
    c = np.array(center) + np.array([[0.0, -width / 2, 0.0], [0.0, width / 2, 0.0]])
    return Grasp(world_from_object @ T, width, c @ R.T + world_from_object[:3, 3],
                 np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]) @ R.T, np.full(2, mu),
                 np.zeros(2), 0.0, f"uniform:{mu:g}")


def _critical(values, ok) -> float | None:
    """Return the midpoint between the last holding value and the first failing one
    (None when none fails; the first value when it fails already)."""
    bad = np.flatnonzero(~np.asarray(ok, dtype=bool))
    if not len(bad):
        return None
    i = bad[0]
    return float(values[i]) if i == 0 else 0.5 * (values[i - 1] + values[i])


def _trials(spec, grasp_of, force):
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(spec, seed=0) as robot:
        T = robot.object_pose()
        g = grasp_of(T)
        robot.reset(0)
        return T, g, robot.execute(g, grasp_force=force)


def _fit(hold_at, lo: float, hi: float) -> float:
    """Return the parameter in [lo, hi] where ``hold_at`` (increasing) crosses 1."""
    if hold_at(lo) >= 1.0:
        return lo
    if hold_at(hi) < 1.0:
        return hi
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if hold_at(mid) < 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def finger_check(*, mus=(0.3, 0.6), grasp_force: float = 20.0,
                 params: HoldParams | None = None) -> dict:
    """Run both checks; return the trials, the model's margins, the critical values and the
    fitted ``torsion_radius`` / ``patch_radius`` (m)."""
    params = replace(params or HoldParams(), grip_force=grasp_force)
    hx, hy, hz = _BAR
    out = {"torsion": [], "tilt": {}, "default_finger": {
        "torsion_radius": params.contact_radius, "patch_radius": params.patch_radius}}
    fits = []
    for mu in mus:
        rows = [_trials(bar_object(mu), lambda T, d=d, mu=mu: top_down_grasp(
            T, (d, 0.0, 1.2 * hz), 2 * hy, mu), grasp_force) for d in _OFFSETS]
        T = rows[0][0]
        com = T[:3, 3] + T[:3, :3] @ np.array([0.0, 0.0, hz])
        grasps = [r[1] for r in rows]

        def hold_with(p, grasps=grasps, com=com, mu=mu):
            return hold_margin(np.stack([g.contacts for g in grasps]),
                               np.stack([g.normals for g in grasps]),
                               np.full((len(grasps), 2), mu),
                               np.stack([g.pose for g in grasps]), com, _BAR_MASS, p)[0]

        ok = [r[2].success for r in rows]
        d_sim = _critical(_OFFSETS, ok)
        hold = hold_with(params)
        entry = {"mu": mu, "offsets_m": list(_OFFSETS), "trial_success": ok,
                 "trial_stage": [r[2].stage.value for r in rows],
                 "hold_default": [float(h) for h in hold],
                 "critical_offset_sim_m": d_sim,
                 "critical_offset_model_m": _critical(_OFFSETS, hold >= 1.0)}
        if d_sim:
            i = int(np.argmin(np.abs(np.asarray(_OFFSETS) - d_sim)))
            target = [grasps[i]] if _OFFSETS[i] == d_sim else None
            if target is None:  # a grasp at the midpoint itself
                target = [top_down_grasp(T, (d_sim, 0.0, 1.2 * hz), 2 * hy, mu)]
            r_c = _fit(lambda r, t=target: hold_with(replace(params, contact_radius=r), t)[0],
                       1e-4, 0.05)
            entry["fitted_torsion_radius_m"] = r_c
            fits.append(r_c)
        out["torsion"].append(entry)
    w, t, h = _TUB
    center = (0.0, w - t / 2, h - 0.012)
    rows = [_trials(tub_object(m), lambda T: top_down_grasp(T, center, t, _TUB_MU), grasp_force)
            for m in _TUB_MASSES]
    T = rows[0][0]
    com = T[:3, 3] + T[:3, :3] @ _tub_com()
    g = rows[0][1]

    def tub_hold(p, m):
        return float(hold_margin(g.contacts[None], g.normals[None], np.full((1, 2), _TUB_MU),
                                 g.pose[None], com, m, p)[0][0])

    ok = [r[2].success for r in rows]
    m_sim = _critical(_TUB_MASSES, ok)
    torsion_fit = float(np.mean(fits)) if fits else params.contact_radius
    tuned = replace(params, contact_radius=torsion_fit)
    out["tilt"] = {"mu": _TUB_MU, "masses_kg": list(_TUB_MASSES), "trial_success": ok,
                   "trial_stage": [r[2].stage.value for r in rows],
                   "hold_default": [tub_hold(params, m) for m in _TUB_MASSES],
                   "com_inside_wall_m": float(w - t / 2 - _tub_com()[1]),
                   "critical_mass_sim_kg": m_sim,
                   "critical_mass_model_kg": tub_hold(params, 1.0)}
    patch = 0.0
    if m_sim:
        patch = _fit(lambda a: tub_hold(replace(tuned, patch_radius=a), m_sim), 0.0, 0.05)
    out["tilt"]["fitted_patch_radius_m"] = patch
    out["fitted_finger"] = {"torsion_radius": torsion_fit, "patch_radius": patch}
    return out
