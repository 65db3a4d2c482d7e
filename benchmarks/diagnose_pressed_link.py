"""Which material did the pad really press? The association's samples against pybullet's contacts.

Usage::

    nice -n 10 .venv/bin/python benchmarks/diagnose_pressed_link.py RUNS [--strokes K]
        [--json OUT]

``RUNS`` is the folder of an ``fgrasp experiment generalise`` run (its ``objects/`` and
``runs/``). Every recorded stroke of every object is made again in pybullet with the
stroke's own start, end and press. At each physics step the contact points between the
hand and the object are read. This is ground truth, and it never reaches the estimator.
For each sample of the new trace the script records:

- the link the pad pressed most (the largest summed normal force), and the share of the
  normal force that link carries;
- that link's part, from the scene's ``link_part``.

The new trace is then associated as the estimator does it
(:func:`friction_model.association.associate`, the defaults), once with the located
contacts and once with the raw forward-kinematics ones (``locate=False``). Printed per
object and in total:

- the kept samples whose cloud point lies on a part other than the one the pad pressed;
- the mean share of the pressed link;
- each material's median reading against its true friction.

Use it on the tuning seeds (``friction_model.params.TUNING_SEEDS``) or validation seeds,
never to choose on held-out objects. The stroke is made again, not replayed: its samples
are the same stroke's, but they differ from the recorded ones by the sensor noise.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import warnings

import numpy as np


def _pressed_links(robot, start, end, press):
    """Make the stroke; return (trace, per-sample [(link, share)])."""
    import robot_bridge.sim.exploration as ex

    steps = []
    read = ex._Sensor.read

    def spy(self):
        steps.append((ex.link_normal_forces(self.panda.scene), self.panda.link_pose()))
        return read(self)

    ex._Sensor.read = spy
    try:
        trace = robot.explore(start, end, normal_force=5.0, press_direction=press)
    finally:
        ex._Sensor.read = read
    # a sample is taken at the step whose gripper pose gives its contact: match by time
    t = trace.t
    k = np.round((t - t[0]) / ex.TIME_STEP).astype(int)
    tips = np.array([T[:3, 3] for _, T in steps])
    best = min(range(len(steps) - int(k[-1])),
               key=lambda off: float(np.linalg.norm(
                   np.diff(tips[off + k] - trace.contact_xyz, axis=0), axis=1).sum()))
    out = []
    for i in best + k:
        by = steps[i][0]
        total = sum(by.values())
        out.append((max(by, key=by.get), max(by.values()) / total) if total > 0
                   else (-2, 0.0))
    return trace, out


def diagnose_object(runs_dir: str, name: str, n_strokes: int) -> dict | None:
    from fgrasp_app.experiment.generalise import load_run
    from friction_model.association import associate
    from friction_model.filtering import filter_cloud
    from friction_model.haptics import concatenate_traces
    from robot_bridge.objects.geometry import part_index
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    folder = os.path.join(runs_dir, "runs", name)
    with open(os.path.join(folder, "run.json")) as fh:
        meta = json.load(fh)
    seed = int(name.split("_")[1])
    cloud, T, _ = load_run(folder)
    obj = cloud.select(filter_cloud(cloud, seed=seed).index)
    traces, links = [], []
    with PybulletBackend(os.path.join(runs_dir, "objects", name, name + ".json"),
                         seed=seed) as robot:
        spec, link_part = robot.spec, np.asarray(robot.scene.link_part)
        for st in meta["strokes"][:n_strokes]:
            try:
                tr, ln = _pressed_links(robot, np.array(st["start"]), np.array(st["end"]),
                                        -np.array(st["up"]))
            except Exception as exc:   # a stroke the arm cannot make again: reported
                print(f"{name}: stroke not made again ({exc})", file=sys.stderr)
                continue
            traces.append(tr)
            links += ln
    if not traces:
        return None
    trace = concatenate_traces(traces)
    link = np.array([x[0] for x in links])
    share = np.array([x[1] for x in links])
    pressed = np.where((link >= 0) & (link < len(link_part)),
                       link_part[np.clip(link, 0, len(link_part) - 1)], -1)
    point_part = part_index(spec, obj.xyz, world_from_object=T, max_distance=0.01)
    mu_true = np.asarray(spec.mu, float)
    row = {"name": name, "samples": len(trace),
           "pressed_share_mean": float(share[pressed >= 0].mean()) if (pressed >= 0).any()
           else None}
    for label, locate in (("located", True), ("raw", False)):
        a = associate(trace, obj.xyz, obj.rgb, locate=locate)
        part = point_part[a.point_index]
        p = pressed[a.sample_index]
        known = p >= 0
        readings = {int(m): {"median": float(np.median(a.mu[part == m])),
                             "true": float(mu_true[m]), "n": int((part == m).sum())}
                    for m in np.unique(part[part >= 0])}
        row[label] = {"kept": int(known.sum()), "wrong_part": int((known & (part != p)).sum()),
                      "readings": readings}
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs")
    ap.add_argument("--strokes", type=int, default=2)
    ap.add_argument("--json")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    rows = []
    for folder in sorted(glob.glob(os.path.join(args.runs, "runs", "gen_*"))):
        name = os.path.basename(folder)
        if not os.path.exists(os.path.join(folder, "run.json")):
            continue
        row = diagnose_object(args.runs, name, args.strokes)
        if row is None:
            continue
        rows.append(row)
        loc, raw = row["located"], row["raw"]
        print(f"{name}: pressed-link share {row['pressed_share_mean']:.2f}; wrong part "
              f"located {loc['wrong_part']}/{loc['kept']}, raw {raw['wrong_part']}/"
              f"{raw['kept']}; readings (median vs true) " + ", ".join(
                  f"{r['median']:.2f}/{r['true']:.2f}" for r in loc["readings"].values()
                  if r["n"] >= 5), flush=True)
    total = {}
    for label in ("located", "raw"):
        kept = sum(r[label]["kept"] for r in rows)
        wrong = sum(r[label]["wrong_part"] for r in rows)
        err = [abs(v["median"] - v["true"]) for r in rows
               for v in r[label]["readings"].values() if v["n"] >= 5]
        total[label] = {"kept": kept, "wrong_part": wrong,
                        "wrong_share": wrong / kept if kept else None,
                        "reading_error_median": float(np.median(err)) if err else None,
                        "reading_error_p90": float(np.percentile(err, 90)) if err else None}
        print(f"{label}: wrong part {wrong}/{kept} = {wrong / max(kept, 1):.3f}; per-material "
              f"reading error median {total[label]['reading_error_median']:.3f}, p90 "
              f"{total[label]['reading_error_p90']:.3f} ({len(err)} materials)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"runs": args.runs, "total": total, "rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
