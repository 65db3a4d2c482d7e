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

A third family checks the torsion where the pad does not lie flat on a large
face (:func:`patch_check`): the bar grasped so high that the pad overlaps only a
strip of its face (``strip``), and cylinders of a few radii lying on their side
between two square end plates (``cylinder``), each grasped across at growing
offsets from the centre of mass. The model's critical offset (bisected on the
offset) is given with the uniform lever ``r_c`` and with the patch model's
per-contact levers (:mod:`grasp_service.contact_patch`), and the patch model's
``gap`` and flatness limit are fitted together to all six cases. The patch is
predicted on the mesh the planner would have (``geometry="rebuilt"``, the default:
the object captured from the study's three views, the table removed, and the
points re-built by the meshing stage's defaults, as in a grasp study) or on the
generated shape's exact mesh (``"exact"``, a perfect reconstruction): the model is
applied to re-built meshes, so it is identified on them.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fgrasp_core.errors import InputError
from grasp_service.contact_patch import (
    FLAT_CURVATURES,
    GAPS,
    PAD_Z,
    PatchParams,
    patch_scales,
    torsion_levers,
)
from grasp_service.grasp import Grasp
from grasp_service.hold import HoldParams, hold_margin

__all__ = ["finger_check", "patch_check", "bar_object", "tub_object", "cylinder_object",
           "shape_mesh", "rebuilt_mesh", "top_down_grasp", "PATCH_GEOMETRIES"]

#: Where the patch check predicts the pads' patches: the re-built mesh or the exact one.
PATCH_GEOMETRIES = ("rebuilt", "exact")

_BAR = (0.12, 0.011, 0.015)        # bar half extents, m (the hammer shaft's cross-section)
_BAR_MASS = 0.4                    # kg
_OFFSETS = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08)
_TUB = (0.035, 0.005, 0.08)        # outer half-width, wall, height (m)
_TUB_MASSES = (0.1, 0.2, 0.4, 0.8, 1.2, 1.6, 2.0)
_TUB_MU = 0.6
_CYL_HALF_LENGTH = 0.1            # m
_CYL_PLATE = 0.008                 # end plate thickness, m
_CYL_RADII = (0.015, 0.025, 0.035)
_CYL_OFFSETS = (0.0, 0.002, 0.004, 0.006, 0.008, 0.012, 0.016, 0.024, 0.04)
_STRIPS = (0.004, 0.008, 0.012)    # height (m) of the bar's face strip the pad overlaps
_PATCH_MU = 0.6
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


def cylinder_object(radius: float, mu: float, mass: float = _BAR_MASS) -> dict:
    """Return the object file of a cylinder of ``radius`` lying along x on two square end
    plates (which keep it from rolling), friction ``mu``, ``mass`` kg."""
    spec = _spec(f"finger_cylinder_{radius:g}_{mu:g}", mu, mass, [])
    h, t = _CYL_HALF_LENGTH, _CYL_PLATE
    spec["parts"][0]["shapes"] = [
        {"type": "cylinder", "radius": radius, "length": 2 * h, "position": [0.0, 0.0, radius],
         "rpy": [0.0, np.pi / 2, 0.0]},
        *({"type": "box", "half_extents": [t / 2, radius, radius],
           "position": [sx * (h + t / 2), 0.0, radius]} for sx in (1.0, -1.0))]
    return spec


def shape_mesh(spec: dict, world_from_object):
    """Return the mesh (``trimesh.Trimesh``, world frame) of a generated object's boxes and
    cylinders: what a perfect reconstruction would give the planner."""
    import trimesh

    parts = []
    for part in spec["parts"]:
        for sh in part["shapes"]:
            if sh["type"] == "box":
                m = trimesh.creation.box(2 * np.asarray(sh["half_extents"]))
            else:
                m = trimesh.creation.cylinder(radius=sh["radius"], height=sh["length"],
                                              sections=128)
            T = trimesh.transformations.euler_matrix(*sh.get("rpy", (0.0, 0.0, 0.0)), "sxyz")
            T[:3, 3] = sh["position"]
            m.apply_transform(np.asarray(world_from_object) @ T)
            parts.append(m)
    return trimesh.util.concatenate(parts)


def rebuilt_mesh(spec: dict, views: int = 3):
    """Return the mesh (``trimesh.Trimesh``, world frame) the planner would get of a
    generated object: captured from ``views`` camera views in pybullet, the table and
    stray points removed (:func:`friction_model.filtering.filter_cloud`), re-built with
    the meshing stage's defaults (:func:`meshing.reconstruct.reconstruct_with_report`;
    the friction, one value, does not matter to the shape)."""
    from friction_model.estimated_cloud import EstimatedCloud
    from friction_model.filtering import filter_cloud
    from meshing.reconstruct import reconstruct_with_report
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend(spec, seed=0) as robot:
        cloud = robot.capture(views)
    obj = cloud.select(filter_cloud(cloud, seed=0).index)
    n = len(obj)
    est = EstimatedCloud(obj, np.full(n, _PATCH_MU), np.zeros(n), np.zeros(n, dtype=np.int64),
                         np.zeros(n, dtype=bool))
    return reconstruct_with_report(est)[0].mesh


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
                 params: HoldParams | None = None, patch: bool = True) -> dict:
    """Run both checks; return the trials, the model's margins, the critical values and the
    fitted ``torsion_radius`` / ``patch_radius`` (m); with ``patch``, also
    :func:`patch_check` with the fitted finger, and ``torsion_model``: ``patch`` where its
    critical offsets are nearer the trials' than the uniform lever's (in log offset)."""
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
    patch_fit = 0.0
    if m_sim:
        patch_fit = _fit(lambda a: tub_hold(replace(tuned, patch_radius=a), m_sim), 0.0, 0.05)
    out["tilt"]["fitted_patch_radius_m"] = patch_fit
    out["fitted_finger"] = {"torsion_radius": torsion_fit, "patch_radius": patch_fit}
    if patch:
        out["patch"] = pc = patch_check(replace(tuned, patch_radius=patch_fit),
                                        grasp_force=grasp_force)
        out["fitted_finger"]["torsion_model"] = (
            "patch" if pc["log_error_patch"] < pc["log_error_uniform"] else "uniform")
    return out


def _hold_at(grasps, com, mass, mu, params, finger=None):
    return hold_margin(np.stack([g.contacts for g in grasps]),
                       np.stack([g.normals for g in grasps]), np.full((len(grasps), 2), mu),
                       np.stack([g.pose for g in grasps]), com, mass, params,
                       torsion_radii=None if finger is None else finger[..., 0],
                       patch_radii=None if finger is None else finger[..., 1])


def _patch_finger(mesh, grasp, params: HoldParams, patch: PatchParams) -> np.ndarray:
    """Return the patch model's torsion lever and pad half-size ``(1, 2, 2)`` of a grasp."""
    rho = patch_scales(mesh, grasp.contacts[None], grasp.pose[None], patch)
    lever = torsion_levers(mesh, grasp.contacts[None], grasp.pose[None], params.contact_radius,
                           patch, scales=rho)
    return np.stack([lever, params.patch_radius * rho], axis=-1)


def _model_offset(grasp_at, com, mass, mu, params, mesh=None, patch=None, hi=0.1) -> float:
    """Return the offset (m) where the model's margin crosses 1 (bisected; ``hi`` when it
    holds there): uniform levers, or the patch model's on ``mesh`` when ``patch`` is given."""
    def holds(d):
        g = grasp_at(d)
        finger = None if patch is None else _patch_finger(mesh, g, params, patch)
        return _hold_at([g], com, mass, mu, params, finger)[0] >= 1.0

    lo = 0.0
    if not holds(lo):
        return 0.0
    if holds(hi):
        return hi
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return 0.5 * (lo + hi)


def _patch_cases(grasp_force: float):
    """Yield ``(case, spec, offsets, grasp_of(T, d), com_in_object)`` of the patch check."""
    hx, hy, hz = _BAR
    for h in _STRIPS:
        # the pad's lower edge (the fingertip, PAD_Z[1] past the grasp centre) h below the top
        z = 2 * hz + PAD_Z[1] - h
        yield ({"family": "strip", "strip_height_m": h}, bar_object(_PATCH_MU), _OFFSETS,
               lambda T, d, z=z: top_down_grasp(T, (d, 0.0, z), 2 * hy, _PATCH_MU),
               np.array([0.0, 0.0, hz]), _BAR_MASS)
    for r in _CYL_RADII:
        yield ({"family": "cylinder", "radius_m": r}, cylinder_object(r, _PATCH_MU),
               _CYL_OFFSETS, lambda T, d, r=r: top_down_grasp(T, (d, 0.0, r), 2 * r, _PATCH_MU),
               np.array([0.0, 0.0, r]), _BAR_MASS)


def patch_check(params: HoldParams, *, grasp_force: float = 20.0,
                gaps=GAPS, flats=FLAT_CURVATURES, geometry: str = "rebuilt") -> dict:
    """Run the strip and cylinder trials; return per case the simulator's critical offset
    and the model's with the uniform lever and with the patch model, and the patch model's
    ``gap`` and flatness limit fitted together to every case (least squares in log offset
    over the grid ``flats`` x ``gaps``; the identified values are
    :data:`grasp_service.contact_patch.IDENTIFIED_GAP` and ``FLAT_CURVATURE``).

    ``params.contact_radius`` is the full pad's lever (the bar's fit). ``geometry``
    (:data:`PATCH_GEOMETRIES`): the patches on the re-built mesh (:func:`rebuilt_mesh`,
    what the planner has) or on the exact one (:func:`shape_mesh`).
    """
    if geometry not in PATCH_GEOMETRIES:
        raise InputError(f"geometry: expected one of {', '.join(PATCH_GEOMETRIES)}, got "
                         f"{geometry!r}", field="geometry", code="format")
    patch = params.patch_params()
    cases = []
    for case, spec, offsets, grasp_of, com_obj, mass in _patch_cases(grasp_force):
        rows = [_trials(spec, lambda T, d=d, go=grasp_of: go(T, d), grasp_force)
                for d in offsets]
        T = rows[0][0]
        com = T[:3, 3] + T[:3, :3] @ com_obj
        mesh = shape_mesh(spec, T) if geometry == "exact" else rebuilt_mesh(spec)
        ok = [r[2].success for r in rows]

        def grasp_at(d, go=grasp_of, T=T):
            return go(T, d)

        g0 = grasp_at(0.0)
        levers = torsion_levers(mesh, g0.contacts[None], g0.pose[None], params.contact_radius,
                                patch)[0]
        cases.append({**case, "mu": _PATCH_MU, "mass_kg": mass, "offsets_m": list(offsets),
                      "trial_success": ok, "trial_stage": [r[2].stage.value for r in rows],
                      "critical_offset_sim_m": _critical(offsets, ok),
                      "critical_offset_uniform_m": _model_offset(grasp_at, com, mass,
                                                                 _PATCH_MU, params),
                      "critical_offset_patch_m": _model_offset(grasp_at, com, mass, _PATCH_MU,
                                                               params, mesh, patch),
                      "levers_m": [float(x) for x in levers],
                      "_fit": (grasp_at, com, mass, mesh)})
    scored = [c for c in cases if c["critical_offset_sim_m"]]
    fitted, fitted_flat = patch.gap, patch.flat_curvature
    if scored:
        def loss(gap, flat):
            pp = PatchParams(gap=float(gap), floor=patch.floor, flat_curvature=float(flat))
            err = [np.log(max(_model_offset(*c["_fit"][:3], _PATCH_MU, params, c["_fit"][3],
                                            pp), 1e-4) / c["critical_offset_sim_m"])
                   for c in scored]
            return float(np.sum(np.square(err)))
        grid = [(g, f) for f in flats for g in gaps]
        losses = [loss(g, f) for g, f in grid]
        fitted, fitted_flat = (float(v) for v in grid[int(np.argmin(losses))])
        refit = PatchParams(gap=fitted, floor=patch.floor, flat_curvature=fitted_flat)
        for c in cases:
            c["critical_offset_patch_fitted_gap_m"] = _model_offset(
                *c["_fit"][:3], _PATCH_MU, params, c["_fit"][3], refit)
    for c in cases:
        del c["_fit"]

    def log_error(key):
        err = [np.log(max(c[key], 1e-4) / c["critical_offset_sim_m"]) for c in cases
               if c["critical_offset_sim_m"]]
        return float(np.sqrt(np.mean(np.square(err)))) if err else None

    return {"cases": cases, "geometry": geometry, "gap_m": patch.gap, "floor_m": patch.floor,
            "flat_curvature_per_m": patch.flat_curvature, "fitted_gap_m": fitted,
            "fitted_flat_curvature_per_m": fitted_flat,
            "torsion_radius_m": params.contact_radius,
            "log_error_uniform": log_error("critical_offset_uniform_m"),
            "log_error_patch": log_error("critical_offset_patch_m")}
