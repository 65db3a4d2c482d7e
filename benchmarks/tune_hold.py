"""Choose p_hold's centre-of-mass spread and friction model-error term on tuning objects.

The planner assumes a uniform density over the mesh it built; a real object's
density is not uniform (a hammer's steel head, a brush's wooden back), and the
friction estimate's variance does not cover the model's whole error (the
linearised cone, the finger model, the simulator's contact). p_hold marginalises
over both (``grasp_service/hold_probability.py``): centre-of-mass offsets scaled
by the object's extent along its principal axes (``com_spread``) and a
model-error standard deviation added to each contact's friction
(``mu_model_sd``). This script calibrates the two on generated objects of **uneven
per-material density** (``generate_object(..., uneven_density=True)``) of one
seed range, never on the library or on the held-out seeds:

``collect``: generate the objects, identify the finger (as the grasp study
does), and for each object run the study's perception (capture, one stroke,
estimate, mesh), plan with ``estimated``, and execute a sample stratified over
the Ferrari-Canny range. The mesh and every executed grasp with its outcome are
written to ``DIR`` (``trials.jsonl``, ``meshes/``).

``moments``: calibrate each term against what it models, on the same runs:
``com_spread`` is the RMS of the true centre of mass's offset from the assumed
one (uniform density over the reconstructed mesh) in half extents along the
reconstructed solid's principal axes; ``mu_model_sd`` the model error that
gives the estimate's standardised friction error at the executed contacts a
unit mean square. **These are the chosen values** (``grasp_service/hold_params.py``).

``materials``: the material hypotheses (``grasp_service/material_com.py``: the
centre of mass, per part of the mesh's materials, from a log-uniform density
prior): how they cover the true centre of mass (the rank of the true offset among
64 hypotheses along the longest axis, per object) and p_hold's calibration for
each ``n_com`` of :data:`N_COMS` (and with the generic spread, before), on the
executed grasps (meshes collected before the material labels have none: re-collect).

``pad-friction``: each contact's friction from the faces its pad bears on
(``HoldParams.pad_friction``) against the nearest face's, with the study's finger
(the patch model), on the executed grasps of the tuning folder (the choice: the
lower log loss), then reported on a held-out folder and, with ``--study``, on a
grasp study's calibration trials (its ``runs.jsonl``).

``sweep``: re-score the executed grasps with every ``(com_spread, mu_model_sd)``
of the grid (no new trials: the outcomes do not depend on the model), and print
the mean log loss (a proper scoring rule, so it rewards calibration, not only
ranking), the Brier score, the AUC and the share of p_hold exactly 0 or 1 of
each; ``--at SPREAD SD`` scores one pair (the chosen values; the held-out seeds).
The grid's least log loss is not the choice: on the tuning objects it runs to
the grid's edge (0.6, 0.6), where p_hold is flattened towards the base rate,
because most failures there are not what either term models (the AUC is
0.58-0.64 over the whole grid; see the README).

Usage::

    nice -n 10 .venv/bin/python benchmarks/tune_hold.py collect -o tune --seeds 0-29
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py moments tune
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py sweep tune
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py sweep tune --at 0.08 0.13
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py collect -o held --seeds 1000-1029
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py sweep held --at 0.08 0.13
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py sweep held --at 0 0
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py materials tune   # n_com, coverage
    nice -n 10 .venv/bin/python benchmarks/tune_hold.py materials held
    .venv/bin/python benchmarks/tune_hold.py rescore-study out-grasps   # same trials, old p_hold
    .venv/bin/python benchmarks/tune_hold.py pad-friction tune --held-out held --study DIR
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

#: The grid swept (the chosen values are in grasp_service/hold.py).
SPREADS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6)
MODEL_SDS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
# Executed grasps per object (stratified over the Ferrari-Canny range), and plan options
# as the grasp study's (fgrasp_app/experiment/grasp_study.py).
_CALIBRATION = 12
_STRATA = 6
_EPS = 1e-3   # p_hold is clipped to [eps, 1 - eps] in the log loss


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def collect(out: str, seeds: list[int], calibration: int = _CALIBRATION) -> None:
    """Run the trials on the uneven-density generated objects of ``seeds``; write ``out``."""
    from fgrasp_app.experiment.commands import local_service
    from fgrasp_app.experiment.finger_check import finger_check
    from fgrasp_app.experiment.grasp_stats import stratified_sample
    from fgrasp_app.experiment.grasp_study import StudyConfig
    from grasp_service.grasp import grasps_from_dicts
    from robot_bridge.objects.generator import generate_object
    from robot_bridge.objects.library import load_object
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    root = Path(out)
    (root / "meshes").mkdir(parents=True, exist_ok=True)
    config = StudyConfig()
    if (root / "finger.json").exists():   # identified by an earlier collect into this folder
        finger = json.loads((root / "finger.json").read_text())
    else:
        finger = finger_check(mus=(0.3, 0.6), grasp_force=config.grasp_force)["fitted_finger"]
        (root / "finger.json").write_text(json.dumps(finger))
    config = replace(config, **finger)
    print(f"finger: {finger}", file=sys.stderr)
    log = open(root / "trials.jsonl", "a")
    with warnings.catch_warnings(), local_service(workers=2) as client:
        warnings.simplefilter("ignore")
        for seed in seeds:
            t0 = time.perf_counter()
            try:
                obj = generate_object(seed, root / "objects", uneven_density=True, force=True)
                spec = load_object(obj.file)
                with PybulletBackend(obj.file, seed=0) as robot:
                    mesh_ply = _perceive_any(robot, spec, client, config)
                    doc = client.plan(mesh_ply, friction="estimated", top_k=200,
                                      n_samples=config.n_candidates, seed=0,
                                      max_tilt=config.max_tilt, object_mass=spec.mass,
                                      grip_force=config.grasp_force, **config.finger())
                    pool = grasps_from_dicts(doc)
                    rng = np.random.default_rng([seed, 18])
                    pick = stratified_sample([g.quality for g in pool], calibration, _STRATA,
                                             rng) if pool else []
                    rows = []
                    for i in pick:
                        robot.reset(0)
                        trial = robot.execute(pool[i], grasp_force=config.grasp_force)
                        rows.append({"grasp": doc["grasps"][i], "success": bool(trial.success),
                                     "stage": trial.stage.value, "reason": trial.reason})
            except Exception as exc:  # every failed run is counted, with its reason
                log.write(json.dumps({"seed": seed, "failed": f"{type(exc).__name__}: {exc}"})
                          + "\n")
                log.flush()
                print(f"seed {seed}: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            mesh_file = root / "meshes" / f"{obj.name}.ply"
            mesh_file.write_bytes(mesh_ply)
            m = np.array([p.mass for p in spec.parts])
            c = np.array([p.centroid() for p in spec.parts])
            log.write(json.dumps({"seed": seed, "object": obj.name, "mass": spec.mass,
                                  "true_com": list(map(float, (m[:, None] * c).sum(0) / m.sum())),
                                  "assumed_com": doc.get("object_mass", {}).get("com"),
                                  "mesh": str(mesh_file.name), "n_valid": doc.get("n_valid"),
                                  "trials": rows}) + "\n")
            log.flush()
            print(f"seed {seed} {obj.name}: {doc.get('n_valid')} valid, "
                  f"{sum(r['success'] for r in rows)}/{len(rows)} held "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    log.close()


def _perceive_any(robot, spec, client, config) -> bytes:
    """Return the mesh PLY of the study's perception (the experimenter's stroke); for an
    object with no face that stroke fits on, one active stroke planned from the cloud
    (as ``fgrasp experiment generalise``'s first), estimated through the service."""
    from fgrasp_app.experiment.grasp_study import _perceive
    from fgrasp_core.checks import InputError
    from robot_bridge.active_exploration import active_estimate

    try:
        return _perceive(robot, spec, client, 0, config)[1]
    except InputError:
        robot.reset(0)
        cloud = robot.capture(config.views)
        res = active_estimate(robot, budget=1, sd_threshold=None, seed=0, cloud=cloud)
        est = client.estimate(cloud.to_ply(), res.steps[-1].trace, seed=0)
        return client.mesh(est.data).data


def _load(folder: str):
    root = Path(folder)
    finger = json.loads((root / "finger.json").read_text())
    runs = [json.loads(line) for line in open(root / "trials.jsonl")]
    return root, finger, runs


def score(folder: str, pairs) -> list[dict]:
    """Return, per ``(com_spread, mu_model_sd)`` pair (or dict of further HoldParams
    fields, e.g. ``{"com_spread": 0.08, "mu_model_sd": 0.13, "n_com": 16}``), the
    calibration of p_hold on the executed grasps of ``folder``."""
    from grasp_service.grasp import grasps_from_dicts
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import score_grasps
    from meshing.friction_mesh import FrictionMesh

    root, finger, runs = _load(folder)
    runs = [r for r in runs if "trials" in r and r["trials"]]
    meshes = {r["object"]: FrictionMesh.from_ply((root / "meshes" / r["mesh"]).read_bytes())
              for r in runs}
    out = []
    for pair in pairs:
        fields = dict(pair) if isinstance(pair, dict) else \
            {"com_spread": pair[0], "mu_model_sd": pair[1], "material_com": False}
        params = HoldParams(grip_force=20.0, contact_radius=finger["torsion_radius"],
                            patch_radius=finger["patch_radius"], **fields)
        spread, sd = params.com_spread, params.mu_model_sd
        t0 = time.perf_counter()
        p, y = [], []
        for r in runs:
            grasps = grasps_from_dicts([t["grasp"] for t in r["trials"]])
            scored, _ = score_grasps(meshes[r["object"]], grasps, object_mass=r["mass"],
                                     params=params)
            p += [g.p_hold for g in scored]
            y += [t["success"] for t in r["trials"]]
        p = np.asarray(p)
        out.append({"com_spread": spread, "mu_model_sd": sd, "n_com": params.n_com,
                    "material_com": params.material_com,
                    "labelled_objects": sum(m.face_material is not None and
                                            len(np.unique(m.face_material)) > 1
                                            for m in meshes.values()),
                    "seconds": round(time.perf_counter() - t0, 1),
                    **_calibration(p, y), "extreme": float(np.mean((p == 0) | (p == 1))),
                    "objects": len(runs)})
    return out


def moments(folder: str) -> dict:
    """Return each term calibrated against what it models, on the objects of ``folder``:

    - ``com_spread``: the RMS, over objects and principal axes, of the true centre of mass's
      offset from the one the planner assumes (uniform density over the reconstructed mesh),
      in half extents of the reconstructed solid along its axes (what
      :func:`grasp_service.object_mass.com_offsets` draws ``z`` in);
    - ``mu_model_sd``: the model error that makes the estimate's standardised error at the
      executed grasps' contacts, ``(mu_est - mu_true) / sqrt(mu_var + sd^2)``, of unit
      mean square (0 when it already is at most 1).
    """
    from grasp_service.object_mass import estimate_mass
    from meshing.friction_mesh import FrictionMesh
    from robot_bridge.objects.geometry import true_friction
    from robot_bridge.objects.library import load_object

    root, _, runs = _load(folder)
    z, err, var = [], [], []
    for r in runs:
        if "mesh" not in r:
            continue
        spec = load_object(root / "objects" / r["object"] / f"{r['object']}.json")
        T = spec.world_from_object()   # the pose it rests at (the simulator settles ~1 mm)
        est = estimate_mass(FrictionMesh.from_ply((root / "meshes" / r["mesh"]).read_bytes()),
                            object_mass=r["mass"])
        true_com = T[:3, :3] @ np.asarray(r["true_com"]) + T[:3, 3]
        z.append((est.axes.T @ (true_com - est.com)) / est.half_extent)
        for t in r["trials"]:
            g = t["grasp"]
            pts = np.asarray(g["contacts"], dtype=np.float64)
            truth = true_friction(spec, pts, world_from_object=T)
            err += list(np.asarray(g["contact_mu"]) - truth)
            var += list(g["contact_mu_var"])
    z, err, var = np.asarray(z), np.asarray(err), np.asarray(var)
    ok = np.isfinite(err)
    err, var = err[ok], var[ok]

    def msz(sd: float) -> float:
        return float(np.mean(err ** 2 / np.maximum(var + sd ** 2, 1e-12)))

    lo, hi = 0.0, 2.0
    if msz(0.0) <= 1.0:
        sd = 0.0
    else:
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if msz(mid) > 1.0 else (lo, mid)
        sd = 0.5 * (lo + hi)
    return {"com_spread": float(np.sqrt(np.mean(z ** 2))),
            "com_z_rms_per_axis": [float(v) for v in np.sqrt(np.mean(z ** 2, axis=0))],
            "com_offset_max_half_extents": float(np.abs(z).max()),
            "objects": int(len(z)), "contacts": int(len(err)),
            "mu_abs_error_mean": float(np.mean(np.abs(err))),
            "mean_square_z_without": msz(0.0), "mu_model_sd": float(sd)}


def material_moments(folder: str, n_com: int = 64) -> dict:
    """Return how the material hypotheses (:mod:`grasp_service.material_com`) cover the true
    centre of mass on the objects of ``folder``, with ``n_com`` hypotheses (more than p_hold
    draws, to see the distribution): per object the rank of the true offset among the
    hypotheses' along the solid's longest axis (uniform over objects if the prior is
    calibrated), the share of objects whose true centre of mass lies inside the hypotheses'
    range there, and the RMS of the true and of the hypothesised offsets in half extents (the
    generic spread's units)."""
    from grasp_service.hold import HoldParams
    from grasp_service.object_mass import com_hypotheses, estimate_mass
    from meshing.friction_mesh import FrictionMesh
    from robot_bridge.objects.library import load_object

    root, _, runs = _load(folder)
    ranks, inside, z_true, z_hyp, n_plain = [], [], [], [], 0
    for r in runs:
        if "mesh" not in r:
            continue
        spec = load_object(root / "objects" / r["object"] / f"{r['object']}.json")
        T = spec.world_from_object()
        est = estimate_mass(FrictionMesh.from_ply((root / "meshes" / r["mesh"]).read_bytes()),
                            object_mass=r["mass"])
        if est.parts is None:
            n_plain += 1
            continue
        true = T[:3, :3] @ np.asarray(r["true_com"]) + T[:3, 3] - est.com
        off, _ = com_hypotheses(est, HoldParams(n_com=n_com, n_draws=max(256, n_com)))
        axis = est.axes[:, int(np.argmax(est.half_extent))]
        h = float(est.half_extent.max())
        t, hyp = float(true @ axis) / h, off @ axis / h
        ranks.append(float(np.mean(hyp < t)))
        inside.append(bool(hyp.min() <= t <= hyp.max()))
        z_true.append(t)
        z_hyp.extend(hyp.tolist())
    ranks = np.asarray(ranks)
    return {"objects_with_parts": len(ranks), "objects_without_parts": n_plain,
            "n_com": n_com,
            "true_inside_hypotheses_range": float(np.mean(inside)) if inside else None,
            "rank_of_true_among_hypotheses": [round(v, 3) for v in ranks],
            "rank_histogram_quartiles": np.histogram(ranks, bins=4, range=(0, 1))[0].tolist(),
            "rms_true_offset_half_extents": float(np.sqrt(np.mean(np.square(z_true))))
            if z_true else None,
            "rms_hypothesis_offset_half_extents": float(np.sqrt(np.mean(np.square(z_hyp))))
            if z_hyp else None}


#: The material model's hypothesis counts swept (``materials``), at the chosen model error.
N_COMS = (4, 8, 16, 32)


def rescore_study(folders, spread: float = 0.0, sd: float = 0.0) -> dict:
    """Return the calibration of p_hold on a grasp study's own calibration trials
    (``runs.jsonl`` of ``fgrasp experiment grasps``, pooled over ``folders``) re-scored
    with other models, next to the study's own p_hold: the same trials, several models.
    Runs that kept their mesh (``mesh_ply_b64``) are re-scored with the full models:
    the generic centre-of-mass spread (``material_com`` off: the p_hold of before the
    material hypotheses) and the material hypotheses (the default); every run also with
    ``(spread 0, sd)`` from its rows alone (no mesh needed)."""
    import base64

    from fgrasp_app.experiment.grasp_stats import roc_auc
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import score_contacts
    from grasp_service.object_mass import MassEstimate, estimate_mass
    from meshing.friction_mesh import FrictionMesh

    if spread:
        raise SystemExit("rescore-study: only --spread 0 (the rows carry no mesh)")
    finger, runs, sets = None, [], {}
    for folder in [folders] if isinstance(folders, str) else folders:
        for line in open(Path(folder, "runs.jsonl")):
            doc = json.loads(line)
            if doc["kind"] == "finger_check":
                finger = doc["doc"]["fitted_finger"]
            elif doc["kind"] == "run":
                runs.append(doc["doc"])
                for label, got in doc["doc"]["sets"].items():
                    k, n = sets.get(label, (0, 0))
                    sets[label] = (k + sum(r["success"] for r in got), n + len(got))
    base = dict(grip_force=20.0, contact_radius=finger["torsion_radius"],
                patch_radius=finger["patch_radius"])
    models = {f"spread 0, mu_model_sd {sd:g}": HoldParams(com_spread=0.0, mu_model_sd=sd,
                                                          material_com=False, **base)}
    with_mesh = all("mesh_ply_b64" in run for run in runs)
    if with_mesh:
        models["generic spread (material_com off)"] = HoldParams(material_com=False, **base)
        models["material hypotheses (default)"] = HoldParams(**base)
    scores = {k: [] for k in ["study", *models]}
    y, rows_all = [], []
    for run in runs:
        rows = run["calibration"]
        if not rows:
            continue
        om = run["object_mass"]
        est = None
        if with_mesh:
            mesh = FrictionMesh.from_ply(base64.b64decode(run["mesh_ply_b64"]))
            est = estimate_mass(mesh, object_mass=om["kg"])
        flat = MassEstimate(om["kg"], om["source"], om["density"], om["volume_m3"],
                            np.asarray(om["com"]), om["com_source"])
        pts = np.asarray([r["contacts"] for r in rows])
        nrm = np.asarray([r["normals"] for r in rows])
        pose = np.asarray([r["pose"] for r in rows])
        mu, var = np.asarray([r["mu"] for r in rows]), np.asarray([r["mu_var"] for r in rows])
        for label, params in models.items():
            m = flat if label.startswith("spread 0") else est
            sc = score_contacts(pts, nrm, mu, mu, var, pose, m, params)
            scores[label] += [float(v) for v in sc.p_hold]
        scores["study"] += [r["p_hold"] for r in rows]
        y += [bool(r["success"]) for r in rows]
        rows_all += rows
    out = {}
    yy = np.asarray(y, dtype=float)
    for label, p in scores.items():
        p = np.asarray(p)
        q = np.clip(p, _EPS, 1 - _EPS)
        out[label] = {"auc": roc_auc(p, yy),
                      "log_loss": float(-np.mean(yy * np.log(q) + (1 - yy) * np.log(1 - q))),
                      "brier": float(np.mean((p - yy) ** 2)),
                      "extreme": float(np.mean((p == 0) | (p == 1))), "n": len(p)}
    out["study_hold_auc"] = roc_auc([r["hold"] for r in rows_all], y)
    out["study_ferrari_canny_auc"] = roc_auc([r["quality"] for r in rows_all], y)
    out["top_five"] = {k: f"{a}/{b}" for k, (a, b) in sets.items()}
    return out


def _calibration(p, y) -> dict:
    from fgrasp_app.experiment.grasp_stats import roc_auc

    p, y = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    q = np.clip(p, _EPS, 1 - _EPS)
    return {"log_loss": float(-np.mean(y * np.log(q) + (1 - y) * np.log(1 - q))),
            "brier": float(np.mean((p - y) ** 2)), "auc": roc_auc(p, y), "n": int(len(y)),
            "rate": float(y.mean()), "mean_p": float(p.mean())}


def study_pad_friction(folder: str) -> dict:
    """Return p_hold's and hold's calibration on a grasp study's calibration trials with
    and without the pad's friction (each run's mesh, mass and the study's finger)."""
    import base64

    from fgrasp_app.experiment.grasp_stats import roc_auc
    from fgrasp_app.experiment.grasp_study import read_journal
    from grasp_service.grasp import Grasp
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import score_grasps
    from meshing.friction_mesh import FrictionMesh

    finger, runs = read_journal(folder)
    out = {}
    for on in (False, True):
        params = HoldParams(grip_force=20.0, contact_radius=finger["torsion_radius"],
                            patch_radius=finger["patch_radius"], torsion_model="patch",
                            pad_friction=on)
        p, h, y = [], [], []
        for run in runs:
            mesh = FrictionMesh.from_ply(base64.b64decode(run["mesh_ply_b64"]))
            rows = run["calibration"]
            grasps = [Grasp(pose=np.array(r["pose"]),
                            width=float(np.linalg.norm(np.subtract(*r["contacts"]))),
                            contacts=np.array(r["contacts"]), normals=np.array(r["normals"]),
                            contact_mu=np.array(r["mu"]), contact_mu_var=np.array(r["mu_var"]),
                            quality=r["quality"], friction_mode="estimated") for r in rows]
            scored, _ = score_grasps(mesh, grasps, object_mass=run["object_mass"]["kg"],
                                     params=params)
            p += [g.p_hold for g in scored]
            h += [g.hold for g in scored]
            y += [r["success"] for r in rows]
        out["pad" if on else "nearest face"] = {**_calibration(p, y),
                                                "auc_hold": roc_auc(h, y)}
    return out


def _line(r: dict) -> str:
    auc = "n/a" if r["auc"] is None else f"{r['auc']:.3f}"
    return (f"com_spread {r['com_spread']:<5g} mu_model_sd {r['mu_model_sd']:<5g} "
            f"log loss {r['log_loss']:.3f}  Brier {r['brier']:.3f}  AUC {auc}  "
            f"p in {{0,1}} {r['extreme']:.0%}  mean p {r['mean_p']:.2f} vs rate {r['rate']:.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("-o", "--out", required=True)
    c.add_argument("--seeds", default="0-29")
    c.add_argument("--calibration", type=int, default=_CALIBRATION)
    rs = sub.add_parser("rescore-study")
    rs.add_argument("folders", nargs="+")
    rs.add_argument("--sd", type=float, default=0.0)
    m = sub.add_parser("moments")
    m.add_argument("folder")
    mm = sub.add_parser("materials", help="the material hypotheses: coverage of the true "
                        "centre of mass, and p_hold's calibration per n_com")
    mm.add_argument("folder")
    pf = sub.add_parser("pad-friction", help="the pad's friction against the nearest "
                        "face's: chosen on FOLDER, reported on the others")
    pf.add_argument("folder")
    pf.add_argument("--held-out")
    pf.add_argument("--study", help="a grasp study's folder (runs.jsonl) to report on")
    pf.add_argument("--json", help="write the figures here")
    s = sub.add_parser("sweep")
    s.add_argument("folder")
    s.add_argument("--at", nargs=2, type=float, metavar=("SPREAD", "SD"),
                   help="report one pair instead of the grid")
    args = ap.parse_args(argv)
    if args.cmd == "collect":
        collect(args.out, _seeds(args.seeds), args.calibration)
        return 0
    if args.cmd == "rescore-study":
        print(json.dumps(rescore_study(args.folders, sd=args.sd), indent=1))
        return 0
    if args.cmd == "moments":
        out = moments(args.folder)
        print(json.dumps(out, indent=1))
        Path(args.folder, "moments.json").write_text(json.dumps(out, indent=1))
        return 0
    if args.cmd == "materials":
        from grasp_service.hold import DEFAULT_COM_SPREAD, DEFAULT_MU_MODEL_SD

        out = {"coverage": material_moments(args.folder)}
        print(json.dumps(out["coverage"], indent=1))
        configs = [{"com_spread": DEFAULT_COM_SPREAD, "mu_model_sd": DEFAULT_MU_MODEL_SD,
                    "material_com": False}]
        configs += [{"com_spread": DEFAULT_COM_SPREAD, "mu_model_sd": DEFAULT_MU_MODEL_SD,
                     "n_com": n} for n in N_COMS]
        rows = score(args.folder, configs)
        for r in rows:
            print(f"material_com {str(r['material_com']):<5} n_com {r['n_com']:<3} "
                  + _line(r) + f"  ({r['seconds']:.0f} s)")
        out["sweep"] = rows
        Path(args.folder, "materials.json").write_text(json.dumps(out, indent=1))
        return 0
    if args.cmd == "pad-friction":
        configs = [{"torsion_model": "patch", "pad_friction": on} for on in (False, True)]
        out = {}
        for label, folder in (("tuning", args.folder), ("held_out", args.held_out)):
            if folder:
                rows = score(folder, configs)
                out[label] = {"nearest face": rows[0], "pad": rows[1]}
        if args.study:
            out["study"] = study_pad_friction(args.study)
        tuned = out["tuning"]
        out["chosen"] = min(("nearest face", "pad"), key=lambda k: tuned[k]["log_loss"])
        for label, block in out.items():
            if label == "chosen":
                continue
            for k, r in block.items():
                auc = "n/a" if r["auc"] is None else f"{r['auc']:.3f}"
                print(f"{label:9s} {k:13s} log loss {r['log_loss']:.3f}  Brier "
                      f"{r['brier']:.3f}  AUC p_hold {auc}  ({r['n']} trials)"
                      + (f"  AUC hold {r['auc_hold']:.3f}" if "auc_hold" in r else ""))
        print(f"chosen on the tuning folder (lower log loss): {out['chosen']}")
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
        return 0
    pairs = [tuple(args.at)] if args.at else [(a, b) for a in SPREADS for b in MODEL_SDS]
    t0 = time.perf_counter()
    rows = score(args.folder, pairs)
    for r in rows:
        print(_line(r))
    print(f"{rows[0]['n']} trials on {rows[0]['objects']} objects ({args.folder}), "
          f"{time.perf_counter() - t0:.0f} s")
    if args.at:
        Path(args.folder, "sweep_at.json").write_text(json.dumps(rows, indent=1))
        return 0
    best = min(rows, key=lambda r: r["log_loss"])
    base = next(r for r in rows if r["com_spread"] == 0 and r["mu_model_sd"] == 0)
    print("without the terms: " + _line(base))
    print("least log loss on the grid: " + _line(best))
    Path(args.folder, "sweep.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    sys.exit(main())
