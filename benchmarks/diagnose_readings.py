"""Each stroke reading against the friction the simulator actually touched, split by cause.

Usage::

    .venv/bin/python benchmarks/diagnose_readings.py RUNS [--samples OUT.npz] [--json OUT]
        [--max-objects N] [--only gen_00002 ...]
    .venv/bin/python benchmarks/diagnose_readings.py --from-samples OUT.npz [--json OUT]

``RUNS`` is the folder of an ``fgrasp experiment generalise`` run on the tuning
seeds (``friction_model.params.TUNING_SEEDS``; any other seed is refused). Each kept
stroke (``runs/<name>/run.json``: start, end, the face's ``up``) is run again in the
simulator with the same press direction the active loop used, and every recorded
sample is compared with pybullet's own contacts at that step (ground truth, for this
diagnosis only; nothing of it reaches the estimator):

- ``read``: ``|f_t| / |f_n|`` of the trace (wrist F/T, split about the press);
- ``press_true``: the summed contact force split about the press (the sensor's error
  is ``read - press_true``);
- ``normal_true``: the same force split about the contacts' own normal (the normal
  used: ``press_true - normal_true``);
- ``mu_link``: the lateral friction of the links touched, weighted by their normal
  force (the finger sticking or a transient: ``normal_true - mu_link``);
- ``mu_assigned``: the true friction of the material of the cloud point the sample is
  associated with (nearest to the recorded contact point; the position/association
  error: ``mu_link - mu_assigned``), and the same for the cloud's own normal split
  (:func:`friction_model.haptics.split_on_surface`).

The four differences add up to ``read - mu_assigned``. Samples touching two
materials at once are flagged ``boundary``; ``part_mesh_true`` is the object
file's material at pybullet's contact point (where it differs from the link
touched, the simulator's collision pieces put one material's friction on
another's face). The summary also re-associates the replayed samples offline
with the old reading (the recorded point, the press split) and the new one
(:func:`friction_model.contact.locate_contacts`) and compares each material's
median reading with its truth.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _instrument():
    """Patch the sim's wrist sensor so each read also records pybullet's contacts."""
    from robot_bridge.sim import exploration

    log: list = []
    original = exploration._Sensor.read

    def read(self):
        s = self.panda.scene
        pb = self.pb
        cs = pb.getContactPoints(s.robot, s.body, physicsClientId=s.client)
        rows = []
        for c in cs:
            # force on the robot from the object: normal along normalOnB (B -> A)
            f = c[9] * np.asarray(c[7]) + c[10] * np.asarray(c[11]) + c[12] * np.asarray(c[13])
            rows.append((c[4], np.asarray(c[6]), np.asarray(c[7]), c[9], f))
        log.append(rows)
        return original(self)

    exploration._Sensor.read = read
    return log


def _link_mu(robot) -> dict:
    import pybullet as pb

    s = robot.scene
    n = pb.getNumJoints(s.body, physicsClientId=s.client)
    return {j: pb.getDynamicsInfo(s.body, j, physicsClientId=s.client)[1] for j in range(n)}


def _press(stroke: dict) -> np.ndarray:
    from robot_bridge.active_exploration import proposal_press_direction

    if stroke.get("up") is None:
        return np.array([0.0, 0.0, -1.0])
    return proposal_press_direction(SimpleNamespace(up=np.asarray(stroke["up"], float),
                                                    start=stroke["start"], end=stroke["end"]))


def replay(runs_dir: str, max_objects: int | None = None, only=None) -> dict:
    """Return per-sample arrays over every kept stroke of ``runs_dir`` (see module doc)."""
    from fgrasp_app.experiment.generalise import load_run
    from friction_model.haptics import friction_samples, split_on_surface
    from friction_model.params import TUNING_SEEDS
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.sim.pybullet_backend import PybulletBackend
    from robot_bridge.sim.scene import TIME_STEP

    log = _instrument()
    out: dict = {k: [] for k in ("obj", "stroke", "read", "press_true", "normal_true",
                                 "mu_link", "mu_assigned", "mu_at_contact", "read_cloud",
                                 "tilt", "cloud_tilt", "pos_err", "boundary", "t_rel",
                                 "fn", "part_assigned", "part_link", "xyz", "press", "tip", "force",
                                 "true_pos", "true_n", "fn_true", "part_mesh_true")}
    clouds: dict = {}
    folders = sorted(glob.glob(os.path.join(runs_dir, "runs", "gen_*")))[:max_objects]
    if only:
        folders = [f for f in folders if os.path.basename(f) in only]
    for oi, folder in enumerate(folders):
        name = os.path.basename(folder)
        seed = int(name.split("_")[1])
        if seed not in TUNING_SEEDS:
            raise SystemExit(f"{name}: seed {seed} is not a tuning seed; diagnose on "
                             f"TUNING_SEEDS only")
        with open(os.path.join(folder, "run.json")) as fh:
            meta = json.load(fh)
        cloud, T, _ = load_run(folder)
        from friction_model.filtering import filter_cloud

        obj = cloud.select(filter_cloud(cloud, seed=seed).index)
        spec_file = os.path.join(runs_dir, "objects", name, name + ".json")
        with PybulletBackend(spec_file, seed=seed) as robot:
            spec = robot.spec
            link_part = {}
            for p, links in enumerate(robot.scene.part_links):
                for j in links:
                    link_part[j] = p
            mu_of = _link_mu(robot)
            cloud_part = part_index(spec, obj.xyz, world_from_object=T, max_distance=0.01)
            from scipy.spatial import cKDTree

            tree = cKDTree(obj.xyz)
            clouds[f"cloud_{oi}"] = obj.xyz
            clouds[f"rgb_{oi}"] = obj.rgb
            clouds[f"part_{oi}"] = cloud_part
            clouds[f"mu_{oi}"] = np.asarray(spec.mu, float)
            for si, st in enumerate(meta["strokes"]):
                press = _press(st)
                log.clear()
                try:
                    tr = robot.explore(np.asarray(st["start"]), np.asarray(st["end"]),
                                       press_direction=press)
                except Exception as exc:  # a replay can fail where the run did not
                    print(f"{name} stroke {si}: {type(exc).__name__}: {exc}", file=sys.stderr)
                    continue
                mu, keep = friction_samples(tr)
                tc = split_on_surface(tr, obj.xyz, press, min_angle=0.0, max_angle=90.0)
                mu_c = np.abs(tc.f_tangential) / np.maximum(np.abs(tc.f_normal), 1e-9)
                _, near = tree.query(tr.contact_xyz)
                t_start = tr.t[0]
                for i in np.flatnonzero(keep):
                    k = int(round(tr.t[i] / TIME_STEP))
                    rows = log[k - 1] if 0 < k <= len(log) else []
                    if not rows:
                        continue
                    fsum = sum(r[4] for r in rows)
                    fn_w = np.array([max(r[3], 0.0) for r in rows])
                    if fn_w.sum() <= 0:
                        continue
                    nrm = sum(w * r[2] for w, r in zip(fn_w, rows, strict=True))
                    nrm = nrm / np.linalg.norm(nrm)
                    pos = sum(w * r[1] for w, r in zip(fn_w, rows, strict=True)) / fn_w.sum()
                    n = -press
                    fnp = float(fsum @ n)
                    ftp = float(np.linalg.norm(fsum - fnp * n))
                    fnn = float(fsum @ nrm)
                    ftn = float(np.linalg.norm(fsum - fnn * nrm))
                    by_link: dict = {}
                    for w, r in zip(fn_w, rows, strict=True):
                        by_link[r[0]] = by_link.get(r[0], 0.0) + w
                    mu_link = sum(mu_of[j] * w for j, w in by_link.items()) / fn_w.sum()
                    parts = {link_part[j]: 0.0 for j in by_link}
                    for j, w in by_link.items():
                        parts[link_part[j]] += w
                    main_part = max(parts, key=parts.get)
                    boundary = sorted(parts.values())[-2] / fn_w.sum() > 0.1 \
                        if len(parts) > 1 else False
                    pa = int(cloud_part[near[i]])
                    # the cloud's normal at the recorded contact (the split's own fit)
                    idx = tree.query_ball_point(obj.xyz[near[i]], 0.008)
                    ctilt = np.nan
                    if len(idx) >= 6:
                        q = obj.xyz[idx] - obj.xyz[idx].mean(axis=0)
                        cn = np.linalg.svd(q, full_matrices=False)[2][-1]
                        ctilt = float(np.degrees(np.arccos(min(1.0, abs(float(cn @ n))))))
                    out["obj"].append(oi)
                    out["stroke"].append(si)
                    out["read"].append(float(mu[np.searchsorted(np.flatnonzero(keep), i)]))
                    out["press_true"].append(ftp / max(fnp, 1e-9))
                    out["normal_true"].append(ftn / max(fnn, 1e-9))
                    out["mu_link"].append(float(mu_link))
                    out["mu_assigned"].append(float(spec.mu[pa]) if pa >= 0 else np.nan)
                    out["mu_at_contact"].append(float(spec.mu[main_part]))
                    out["read_cloud"].append(float(mu_c[i]))
                    out["tilt"].append(float(np.degrees(np.arccos(np.clip(nrm @ n, -1, 1)))))
                    out["cloud_tilt"].append(ctilt)
                    out["pos_err"].append(float(np.linalg.norm(pos - tr.contact_xyz[i])))
                    out["boundary"].append(bool(boundary))
                    out["t_rel"].append(float(tr.t[i] - t_start))
                    out["fn"].append(float(tr.f_normal[i]))
                    out["part_assigned"].append(pa)
                    out["part_link"].append(int(main_part))
                    out["xyz"].append(tr.contact_xyz[i])
                    out["press"].append(press)
                    out["tip"].append(np.full(3, np.nan) if tr.tip_axis is None
                                      else tr.tip_axis[i])
                    out["force"].append(tr.force[i])
                    out["true_pos"].append(pos)
                    out["true_n"].append(nrm)
                    out["fn_true"].append(fnn)
                    out["part_mesh_true"].append(int(part_index(
                        spec, pos[None], world_from_object=T, max_distance=0.01)[0]))
        print(f"{name}: {sum(1 for o in out['obj'] if o == oi)} samples", file=sys.stderr)
    return {k: np.asarray(v) for k, v in out.items()} | clouds | {"names": np.array(
        [os.path.basename(f) for f in folders])}


def _material_errors(data: dict, **assoc_kw) -> np.ndarray:
    """Return |median reading - truth| (one per object and material with >= 3 samples) of
    the samples as :func:`friction_model.association.associate` keeps and assigns them
    (``assoc_kw``: its keywords), truth being the assigned cloud point's material."""
    from friction_model.association import associate
    from friction_model.haptics import HapticTrace
    from friction_model.params import ASSOCIATION

    kw = {"edge_radius": ASSOCIATION.edge_radius, "force_ratio": ASSOCIATION.force_ratio,
          "max_mu": ASSOCIATION.max_mu} | assoc_kw
    rows = []
    for o in np.unique(data["obj"]):
        s = data["obj"] == o
        xyz, part, mu = data[f"cloud_{o}"], data[f"part_{o}"], data[f"mu_{o}"]
        f, n = data["force"][s], -data["press"][s]
        fn = (f * n).sum(1)
        ft = np.linalg.norm(f - fn[:, None] * n, axis=1)
        tr = HapticTrace(data["xyz"][s], ft, fn, np.arange(s.sum()) * 0.01, f,
                         data["press"][s], data["tip"][s])
        a = associate(tr, xyz, data[f"rgb_{o}"], **kw)
        pa = part[a.point_index]
        for p in np.unique(pa[pa >= 0]):
            sel = pa == p
            if sel.sum() >= 3:
                rows.append(abs(float(np.median(a.mu[sel])) - float(mu[p])))
    return np.array(rows)


def summarise(data: dict) -> dict:
    """Return the error split of the replayed samples (see the module doc) as a dict."""
    ok = data["part_assigned"] >= 0
    read, pt, nt, ml, ma = (data[k][ok] for k in ("read", "press_true", "normal_true",
                                                    "mu_link", "mu_assigned"))
    out: dict = {"n_samples": int(ok.sum()), "n_objects": int(len(np.unique(data["obj"]))),
                 "sample_abs_error": {"mean": float(np.mean(np.abs(read - ma))),
                                      "median": float(np.median(np.abs(read - ma)))}}
    out["causes_mean_abs"] = {
        "sensor (F/T against the contact force, both split about the press)":
            float(np.mean(np.abs(read - pt))),
        "normal (press against the contacts' own normal)": float(np.mean(np.abs(pt - nt))),
        "stick or transient (true-normal ratio against the links' mu)":
            float(np.mean(np.abs(nt - ml))),
        "association (the links' mu against the assigned point's material)":
            float(np.mean(np.abs(ml - ma)))}
    tilt, pos = data["tilt"][ok], data["pos_err"][ok]
    wrong = data["part_assigned"][ok] != data["part_link"][ok]
    out["flags"] = {
        "contact tilt from the press (deg): median, p90": [float(np.median(tilt)),
                                                           float(np.percentile(tilt, 90))],
        "contact to recorded point (m): median, p90": [float(np.median(pos)),
                                                       float(np.percentile(pos, 90))],
        "share touching two materials at once": float(np.mean(data["boundary"][ok])),
        "share assigned to another material than the one touched": float(np.mean(wrong)),
        "share of |error| on samples tilted > 5 deg": float(
            np.abs(read - ma)[tilt > 5].sum() / np.abs(read - ma).sum()),
        "share of |error| on samples assigned to the wrong material": float(
            np.abs(read - ma)[wrong].sum() / np.abs(read - ma).sum()),
        "share of |error| in the first 0.1 s of a stroke": float(
            np.abs(read - ma)[data["t_rel"][ok] < 0.1].sum() / np.abs(read - ma).sum())}
    if "part_mesh_true" in data:
        pm = data["part_mesh_true"][ok]
        nb = ~data["boundary"][ok]
        out["flags"]["share (off boundaries) where pybullet's link is not the mesh's "
                     "material at the contact"] = float(
                         np.mean(pm[nb] != data["part_link"][ok][nb]))
    variants = {"recorded point, press split (the old reading)": {"locate": False},
                "located, cloud normal, footprint edges (the new reading)": {},
                "located, cloud normal, no footprint edges": {"footprint_edges": False}}
    out["per_material_abs_median_error"] = {}
    for name, kw in variants.items():
        r = _material_errors(data, **kw)
        out["per_material_abs_median_error"][name] = {
            "n": len(r), "mean": float(r.mean()), "median": float(np.median(r)),
            "p90": float(np.percentile(r, 90)), "over_0.1": int(np.sum(r > 0.1))}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="?", help="a generalise run on the tuning seeds")
    ap.add_argument("--samples", help="write the per-sample arrays here (.npz)")
    ap.add_argument("--from-samples", help="summarise these arrays instead of replaying")
    ap.add_argument("--max-objects", type=int)
    ap.add_argument("--only", nargs="*", help="names of the runs to replay (gen_00002 ...)")
    ap.add_argument("--json", help="write the summary here")
    args = ap.parse_args()
    if args.from_samples:
        data = dict(np.load(args.from_samples))
    elif args.runs:
        data = replay(args.runs, args.max_objects, args.only)
        if args.samples:
            np.savez(args.samples, **data)
    else:
        ap.error("give RUNS or --from-samples")
    summary = summarise(data)
    print(json.dumps(summary, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
