"""The main job in one call: scene cloud + one stroke -> friction map -> mesh -> ranked grasps.

:func:`grasp_from_cloud` runs :func:`friction_model.estimate_friction`,
:func:`meshing.reconstruct_with_report` (Poisson at a depth sized to the object
and the finger pad, decimated to the faces the planner needs) and
:func:`grasp_service.planner.plan` in one process, timing each stage. It is what
``fgrasp grasp`` and the service's ``grasp`` queryable run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from fgrasp_core.checks import InputError
from meshing.params import MESHING

from .params import METRIC, SAMPLER
from .planner import PlanResult, plan

__all__ = ["GraspPipelineResult", "grasp_from_cloud", "PLAN_OPTIONS", "MESH_OPTIONS"]

#: Keywords of :func:`grasp_service.planner.plan` a caller may set: the hand and the
#: table, then the ranking and the hold margin's inputs (mass, density, grip force, finger).
PLAN_OPTIONS = ("n_approaches", "num_edges", "contact_radius", "support_z", "max_tilt",
                "rank", "object_mass", "density", "grip_force", "torsion_radius",
                "patch_radius", "torsion_model")
#: Keywords of :func:`meshing.reconstruct` a caller may set.
MESH_OPTIONS = ("method", "depth", "feature_size", "max_faces", "density_quantile", "max_gap",
                "crop_margin", "k_normals", "orient", "min_component")


@dataclass(frozen=True, eq=False)
class GraspPipelineResult:
    """Everything one pass produced.

    Attributes
    ----------
    estimated : EstimatedCloud
        The object's points with ``mu`` and ``mu_var``.
    estimate_summary : dict
        :func:`friction_model.estimate_friction`'s summary (materials, drops, timing).
    mesh : FrictionMesh
    mesh_report : ReconstructReport
    plan : PlanResult
    timing : dict of str -> float
        Seconds of ``estimate``, ``mesh``, ``plan`` and ``total``.
    """

    estimated: object
    estimate_summary: dict
    mesh: object
    mesh_report: object
    plan: PlanResult
    timing: dict

    def to_dict(self) -> dict:
        """Return the grasp-reply document's content (schemas/grasp-reply.json)."""
        doc = self.plan.to_dict()
        plan_timing = doc.pop("timing")
        s, r = self.estimate_summary, self.mesh_report
        doc.update(
            materials=[{k: m[k] for k in ("mu", "sd", "weight", "rgb") if k in m}
                       for m in s.get("materials", [])],
            n_points=int(s.get("n_points", 0)), n_object_points=int(s.get("n_object_points", 0)),
            mesh={"n_faces": int(r.n_faces), "n_vertices": int(r.n_vertices),
                  "method": r.method, "depth": int(r.depth), "cell_m": float(r.cell),
                  "orient": r.orient},
            timing={k: round(float(v), 6) for k, v in self.timing.items()},
            stage_timing={
                "estimate": {k: round(float(v), 6) for k, v in s.get("timing_s", {}).items()},
                "mesh": {k: round(float(v), 6) for k, v in r.timing.items()},
                "plan": plan_timing})
        return doc


def _check_hold_options(plan_kw: dict) -> None:
    """Raise InputError (naming the field) for a bad rank, mass, density, grip force or
    pad size, before the estimate and the mesh are made."""
    from .hold import DEFAULT_GRIP_FORCE, HoldParams
    from .hold_scores import check_rank
    from .object_mass import MAX_DENSITY, MAX_MASS, check_mass_value

    check_rank(plan_kw.get("rank", "quality"))
    for name, unit, upper in (("object_mass", "kg", MAX_MASS),
                              ("density", "kg/m^3", MAX_DENSITY)):
        if plan_kw.get(name) is not None:
            check_mass_value(plan_kw[name], name, unit, upper)
    HoldParams(grip_force=plan_kw.get("grip_force", DEFAULT_GRIP_FORCE),
               patch_radius=plan_kw.get("patch_radius", 0.0),
               **({"torsion_model": plan_kw["torsion_model"]}
                  if "torsion_model" in plan_kw else {}))


def grasp_from_cloud(cloud, trace, *, friction: str = "lcb:2",
                     n_samples: int = SAMPLER.n_samples, top_k: int = SAMPLER.top_k,
                     seed: int = 0, n_materials: int | None = None,
                     estimate_options: dict | None = None, mesh_options: dict | None = None,
                     plan_options: dict | None = None) -> GraspPipelineResult:
    """Return ranked grasps for the object in a scene cloud after one haptic stroke.

    Parameters
    ----------
    cloud : PointCloud
        The scene in the robot base frame (m), table at z = 0 unless
        ``estimate_options["plane"]`` says otherwise; its ``viewpoints`` (and
        per-point ``extra["view"]``), when the capture knows them, orient the
        normals.
    trace : HapticTrace
        The stroke (m, N, s).
    friction : str
        ``uniform:<mu>``, ``estimated`` or ``lcb:<k>`` (default ``lcb:2``).
    n_samples, top_k, seed
        As for :func:`grasp_service.planner.plan`; ``seed`` also seeds the estimate.
    n_materials : int, optional
        Materials of the mixture (BIC chooses when None).
    estimate_options : dict, optional
        Further keywords of :func:`friction_model.estimate_friction`.
    mesh_options : dict, optional
        Keywords of :func:`meshing.reconstruct` (:data:`MESH_OPTIONS`);
        ``feature_size`` defaults to the planner's ``contact_radius``.
    plan_options : dict, optional
        Keywords of :func:`grasp_service.planner.plan` (:data:`PLAN_OPTIONS`):
        e.g. ``rank="p_hold"`` with ``object_mass`` (kg) orders the grasps by the
        probability that they hold; without a mass the hold margin uses the
        reconstructed mesh's volume x ``density`` (default 1000 kg/m^3), and the
        plan's ``object_mass`` says which.

    Raises
    ------
    InputError
        Unknown options, and everything the three stages raise (an empty cloud,
        a stroke that misses it, no surface, bad planner parameters).
    """
    from friction_model.pipeline import estimate_friction
    from meshing.reconstruct import reconstruct_with_report

    plan_kw = dict(plan_options or {})
    mesh_kw = dict(mesh_options or {})
    for name, given, allowed in (("plan_options", plan_kw, PLAN_OPTIONS),
                                 ("mesh_options", mesh_kw, MESH_OPTIONS)):
        unknown = sorted(set(given) - set(allowed))
        if unknown:
            raise InputError(f"{name}: unknown option(s) {', '.join(unknown)}; expected some "
                             f"of {', '.join(allowed)}", field=name, code="format")
    _check_hold_options(plan_kw)  # a bad mass fails now, not after estimate and mesh
    # the mesh resolves what the finger pad's contact patch can feel
    radius = plan_kw.get("contact_radius", METRIC.contact_radius)
    mesh_kw.setdefault("feature_size", radius if radius >= 5e-4 else MESHING.feature_size)
    timing: dict[str, float] = {}
    t_all = time.perf_counter()
    t = time.perf_counter()
    estimated, summary = estimate_friction(cloud, trace, n_materials=n_materials, seed=seed,
                                           **(estimate_options or {}))
    timing["estimate"] = time.perf_counter() - t
    t = time.perf_counter()
    fmesh, report = reconstruct_with_report(estimated, seed=seed, **mesh_kw)
    timing["mesh"] = time.perf_counter() - t
    t = time.perf_counter()
    result = plan(fmesh, friction=friction, n_samples=n_samples, top_k=top_k, seed=seed,
                  **plan_kw)
    timing["plan"] = time.perf_counter() - t
    timing["total"] = time.perf_counter() - t_all
    return GraspPipelineResult(estimated, summary, fmesh, report, result, timing)
