"""The worker side of the grasp service: jobs run in the service's worker processes.

Each job takes the decoded request (JSON document and blob) and returns
``("ok", header, blob_or_None, work_seconds)`` or ``("err", code, message,
field, reason)``: exceptions are turned into tuples here because an InputError
does not survive pickling with its fields. Meshes of stored objects are kept
per process (the last few, keyed by id, mtime and size), so repeated plans on a
stored object do not re-read and re-index it.
"""

from __future__ import annotations

import math
import sys
import time
import traceback
from collections import OrderedDict

import numpy as np

from fgrasp_core.checks import InputError

from .params import SAMPLER
from .schema import ErrorCode, ServiceError
from .store import ObjectStore

__all__ = ["THREAD_ENV", "run_job", "worker_init", "jsonable"]

_MESH_CACHE: OrderedDict = OrderedDict()
_MESH_CACHE_SIZE = 8


#: Environment variables that bound a worker's threads (read by BLAS at import).
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "FGRASP_THREADS")


def worker_init(threads: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    from . import (
        grasp_pipeline,  # noqa: F401  (import once, not on the first request)
        planner,  # noqa: F401
        quality,
    )

    # the planner's qhull thread pool is sized for a whole machine; a worker gets its share
    quality.set_threads(threads)


def jsonable(obj):
    """Return ``obj`` with numpy values made plain and non-finite floats made None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, str | int | float | bool) or obj is None:
        return obj
    return str(obj)


def load_mesh(data_dir: str, doc: dict, blob: bytes | None):
    from meshing.friction_mesh import FrictionMesh

    oid = doc.get("object_id")
    if oid is None:
        return FrictionMesh.from_ply(blob, default_mu=doc.get("default_mu"))
    store = ObjectStore(data_dir)
    key = (oid, *store.stat_key(oid))
    mesh = _MESH_CACHE.get(key)
    if mesh is None:
        mesh = store.get(oid)
        _MESH_CACHE[key] = mesh
        while len(_MESH_CACHE) > _MESH_CACHE_SIZE:
            _MESH_CACHE.popitem(last=False)
    _MESH_CACHE.move_to_end(key)
    return mesh


_PLAN_KEYS = ("n_samples", "top_k", "seed", "n_approaches", "num_edges", "contact_radius",
              "support_z", "max_tilt")
_HOLD_KEYS = ("rank", "object_mass", "density", "grip_force", "torsion_radius",
              "patch_radius", "torsion_model")


def _do_plan(data_dir, doc, blob):
    from .planner import plan

    mesh = load_mesh(data_dir, doc, blob)
    kw = {k: doc[k] for k in (*_PLAN_KEYS, *_HOLD_KEYS) if k in doc}
    res = plan(mesh, friction=doc.get("friction", "estimated"), **kw)
    return {**res.to_dict(), "version": doc["version"], "object_id": doc.get("object_id"),
            "n_faces": mesh.n_faces, "mesh_reoriented": mesh.reoriented}, None


def _do_hold(data_dir, doc, blob):
    from .grasp import grasps_from_dicts
    from .hold import DEFAULT_GRIP_FORCE, HoldParams
    from .hold_scores import hold_summary, score_grasps

    grasps = grasps_from_dicts(doc["grasps"])
    if not grasps:  # before the mesh is read: the request is wrong whatever the mesh
        raise InputError("grasps: the list is empty; give at least one grasp",
                         field="grasps", code="empty")
    params = HoldParams(grip_force=doc.get("grip_force", DEFAULT_GRIP_FORCE),
                        patch_radius=doc.get("patch_radius", 0.0),
                        **({"contact_radius": doc["torsion_radius"]}
                           if "torsion_radius" in doc else {}),
                        **({"torsion_model": doc.get("torsion_model", "uniform")}
                           if "torsion_radius" in doc or "torsion_model" in doc else {}))
    mesh = load_mesh(data_dir, doc, blob)
    scored, mass = score_grasps(mesh, grasps, friction=doc.get("friction"),
                                object_mass=doc.get("object_mass"), density=doc.get("density"),
                                support_z=doc.get("support_z", 0.0), params=params)
    return {"version": doc["version"], "object_id": doc.get("object_id"),
            "grasps": [g.to_dict() for g in scored], "object_mass": mass.to_dict(),
            "hold_summary": hold_summary(scored, "given")}, None


def _do_compare(data_dir, doc, blob):
    from .compare import compare_modes

    mesh = load_mesh(data_dir, doc, blob)
    kw = {k: doc[k] for k in (*_PLAN_KEYS, "lcb_k", "match_tol") if k in doc}
    out = compare_modes(mesh, uniform_mu=doc["uniform_mu"], **kw)
    return {**out, "object_id": doc.get("object_id")}, None


def _estimate_params(params: dict) -> dict:
    """Return an estimate request's ``params``, checked: known keywords of
    ``estimate_friction`` within their bounds, none given twice (``seed`` and
    ``n_materials`` belong at the top level of the request)."""
    from friction_model.pipeline import check_estimate_params

    for key in ("n_materials", "seed"):
        if key in params:
            raise InputError(f"params.{key}: give {key} at the top level of the request, not "
                             f"in params", field=f"params.{key}", code="duplicate")
    try:
        check_estimate_params(params)
    except InputError as exc:
        raise InputError(f"params.{exc}", field=f"params.{exc.field}", code=exc.code) from None
    return params


def _do_estimate(data_dir, doc, blob):
    from friction_model.haptics import HapticTrace
    from friction_model.pointcloud import PointCloud

    try:
        from friction_model import estimate_friction
    except ImportError as exc:
        raise ServiceError(ErrorCode.INTERNAL, f"friction estimation is not available in this "
                           f"installation ({exc})", reason="missing") from None
    params = _estimate_params(doc.get("params", {}))
    cloud = PointCloud.from_ply(blob)
    trace = HapticTrace.from_dict(doc["trace"])
    est, summary = estimate_friction(cloud, trace, n_materials=doc.get("n_materials"),
                                     seed=doc.get("seed", 0), **params)
    return {"n_points": len(est.cloud), "n_points_in": len(cloud),
            "summary": jsonable(summary)}, est.to_ply()


_MESH_KEYS = ("method", "depth", "feature_size", "max_faces", "density_quantile", "max_gap",
              "orient", "k_normals")


def _do_mesh(data_dir, doc, blob):
    from friction_model.pointcloud import PointCloud
    from meshing import reconstruct

    cloud = PointCloud.from_ply(blob)
    kw = {k: doc[k] for k in (*_MESH_KEYS, "default_mu", "seed") if k in doc}
    fm = reconstruct(cloud, **kw)
    ply = fm.to_ply()
    oid = doc.get("store_as")
    if oid is not None:
        ObjectStore(data_dir).put(oid, ply, validate=False)
    return {"n_faces": fm.n_faces, "n_vertices": len(fm.mesh.vertices), "object_id": oid}, ply


def _do_grasp(data_dir, doc, blob):
    from friction_model.haptics import HapticTrace
    from friction_model.pointcloud import PointCloud

    from .grasp_pipeline import PLAN_OPTIONS, grasp_from_cloud

    params = _estimate_params(doc.get("params", {}))
    cloud = PointCloud.from_ply(blob)
    trace = HapticTrace.from_dict(doc["trace"])
    res = grasp_from_cloud(cloud, trace, friction=doc.get("friction", "lcb:2"),
                           n_samples=doc.get("n_samples", SAMPLER.n_samples),
                           top_k=doc.get("top_k", SAMPLER.top_k),
                           seed=doc.get("seed", 0), n_materials=doc.get("n_materials"),
                           estimate_options=params,
                           mesh_options={k: doc[k] for k in _MESH_KEYS if k in doc},
                           plan_options={k: doc[k] for k in PLAN_OPTIONS if k in doc})
    header = jsonable(res.to_dict())
    header["version"] = doc["version"]  # an fgrasp/2 request gets an fgrasp/2 reply
    oid = doc.get("store_as")
    ply = res.mesh.to_ply() if doc.get("return_mesh") or oid is not None else None
    if oid is not None:
        ObjectStore(data_dir).put(oid, ply, validate=False)
    header["object_id"] = oid
    return header, ply if doc.get("return_mesh") else None


def _do_next_stroke(data_dir, doc, blob):
    from dataclasses import replace

    import numpy as np

    from friction_model.estimated_cloud import EstimatedCloud
    from friction_model.params import PLANNER
    from friction_model.stroke_planning import plan_stroke

    est = EstimatedCloud.from_ply(blob)
    settings = {k: doc[k] for k in ("n_candidates", "reach", "finger_radius") if k in doc}
    if "length" in doc:
        settings["length"] = tuple(doc["length"])
    # the planner of `fgrasp explore --active`: the top, else a side face looking at the
    # robot's base (the base frame's origin), else a short stroke
    refused = [(np.asarray(r["ends"], dtype=np.float64),
                None if r.get("up") is None else np.asarray(r["up"], dtype=np.float64))
               for r in doc.get("refused", ())] or None
    proposal = plan_stroke(est, replace(PLANNER, **settings), seed=doc.get("seed", 0),
                           refused=refused,
                           **{k: doc[k] for k in ("touched_xyz", "strokes", "focus_xyz")
                              if k in doc})
    return proposal.to_dict(), None


def _do_put(data_dir, doc, blob):
    from meshing.friction_mesh import FrictionMesh

    fm = FrictionMesh.from_ply(blob, default_mu=doc.get("default_mu"))
    ply = blob if doc.get("default_mu") is None else fm.to_ply()
    info = ObjectStore(data_dir).put(doc["object_id"], ply, validate=False)
    return info.to_dict(), None


_JOBS = {"plan": _do_plan, "compare": _do_compare, "estimate": _do_estimate,
         "mesh": _do_mesh, "next_stroke": _do_next_stroke, "grasp": _do_grasp, "put": _do_put,
         "hold": _do_hold}


def run_job(op: str, data_dir: str, doc: dict, blob: bytes | None) -> tuple:
    """Run one job in a worker; never raises (exceptions do not pickle their fields)."""
    t0 = time.perf_counter()
    try:
        header, data = _JOBS[op](data_dir, doc, blob)
        return ("ok", header, data, time.perf_counter() - t0)
    except ServiceError as exc:
        return ("err", exc.code.value, exc.message, exc.field, exc.reason)
    except InputError as exc:
        err = ServiceError.from_input_error(exc)
        return ("err", err.code.value, err.message, err.field, err.reason)
    except MemoryError:
        return ("err", ErrorCode.TOO_LARGE.value, f"{op}: ran out of memory", "", "memory")
    except Exception as exc:
        traceback.print_exc(file=sys.stderr)
        return ("err", ErrorCode.INTERNAL.value, f"{op}: {type(exc).__name__}: {exc}", "",
                "exception")
