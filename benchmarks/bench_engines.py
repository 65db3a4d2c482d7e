"""Two physics engines, one grasp set: pybullet against MuJoCo (franky-sim), outcome agreement.

The fixed set: top-down grasps on eight library objects at their rest pose,
closing across the object's narrow horizontal axis, at three positions along its
long axis (centre and +-35 % of the half length) at three heights (30, 60 and
90 % of the object's height); objects under 3 cm at five positions (centre,
+-30 %, +-60 %) and one height, the fingertips 2 mm above the table. The width
of each grasp is the object's chord along the closing axis at that point (ray
cast on the object model); grasps wider than the hand opens or missing the
object are not in the set. Nothing is tuned on the outcomes: the set follows
from the object models alone.

Each grasp runs the same trial in both engines: approach, close at 20 N, lift
back to the start pose, rotate the last joint 90 degrees, hold 1 s, with the same
held rule (both fingers on the object, nothing else touching it, less than 2 cm
of slip in the hand):
- pybullet: the project's PybulletBackend (Panda URDF, its IK and interpolated
  joint control, product friction rule with the fingers at 1.0);
- MuJoCo: FrankaBackend through franky-control against franky-sim (the FR3
  model and hand of franky-sim, libfranka's motion generators, IK on the robot
  model, MuJoCo contacts with the part's friction taking priority, elliptic
  cones, torsional friction (2/3) r_c mu).
Agreement is the fraction of grasps whose success flag is the same in both;
the stage agreement is printed too, and every disagreement is listed.

Writes benchmarks/results/engines.json. Run (about 20 min on a loaded 2-core
machine; franky-sim runs at about half real time there):

    .venv/bin/python benchmarks/bench_engines.py [--objects black_cup ...] [--limit N]
"""

from __future__ import annotations

import argparse
import json
import logging
import pathlib
import platform
import sys
import time

import numpy as np

from grasp_service.grasp import Grasp
from grasp_service.gripper import PANDA_MAX_WIDTH
from robot_bridge.objects.geometry import raycast
from robot_bridge.objects.library import load_object

OBJECTS = ("black_cup", "yellow_mug", "cereal_box", "cloth_roller", "toy_blocks", "brush",
           "hammer", "sandpaper_board")
GRASP_FORCE = 20.0
#: lowest gripper-frame height: the closed fingertips reach 8.8 mm below it
MIN_Z = 0.011


def _grasp(center: np.ndarray, close_axis: np.ndarray, width: float, label: str) -> Grasp:
    """Top-down grasp at ``center`` (world), closing along ``close_axis`` (horizontal)."""
    y = close_axis / np.linalg.norm(close_axis)
    z = np.array([0.0, 0.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = center
    contacts = np.stack([center - width / 2 * y, center + width / 2 * y])
    return Grasp(T, width, contacts, np.stack([y, -y]), np.zeros(2), np.zeros(2), 0.0, label)


def grasp_set(names=OBJECTS) -> list[tuple[str, Grasp]]:
    """Return the fixed ``(object, grasp)`` list (module docstring)."""
    out = []
    for name in names:
        spec = load_object(name)
        T = spec.world_from_object()
        lo, hi = spec.bounds()
        ext = hi - lo
        long_axis, close_axis = (0, 1) if ext[0] >= ext[1] else (1, 0)
        centre = T[:3, :3] @ ((lo + hi) / 2) + T[:3, 3]
        along = T[:3, long_axis]
        across = T[:3, close_axis]
        height = float(ext[2])
        tall = height >= 0.03
        fractions = (0.3, 0.6, 0.9) if tall else (None,)
        for s in ((-0.35, 0.0, 0.35) if tall else (-0.6, -0.3, 0.0, 0.3, 0.6)):
            for f in fractions:
                z = MIN_Z + 0.002 if f is None else max(MIN_Z, f * height)
                p = centre + s * ext[long_axis] / 2 * along
                p[2] = z
                # the chord along the closing axis: rays from both sides
                far = 0.2
                o = np.stack([p - far * across, p + far * across])
                t, part = raycast(spec, o, np.stack([across, -across]), world_from_object=T)
                if not np.all(np.isfinite(t)):
                    continue
                width = 2 * far - float(t.sum())
                if not 0.005 < width <= PANDA_MAX_WIDTH - 0.005:
                    continue
                mid = (o[0] + t[0] * across + o[1] - t[1] * across) / 2
                label = f"{name} s={s:+.2f} h={'low' if f is None else f'{f:.1f}'}"
                out.append((name, _grasp(mid, across, width, label)))
    return out


def run_pybullet(name: str, grasps: list[Grasp]) -> list[dict]:
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    rows = []
    with PybulletBackend(name, seed=0) as robot:
        for g in grasps:
            robot.reset(0)
            t0 = time.perf_counter()
            r = robot.execute(g, grasp_force=GRASP_FORCE)
            rows.append({"success": r.success, "stage": r.stage.value, "reason": r.reason,
                         "displacement": r.displacement, "seconds": time.perf_counter() - t0})
    return rows


def run_mujoco(name: str, grasps: list[Grasp]) -> list[dict]:
    from robot_bridge.franka.backend import FrankaBackend
    from robot_bridge.franka.sim_world import FrankySimWorld

    rows = []
    with FrankySimWorld(name, ft_key=None) as world:
        robot = FrankaBackend(world.hostname, observer=world.observer())
        try:
            for g in grasps:
                robot.reset(0)
                t0 = time.perf_counter()
                r = robot.execute(g, grasp_force=GRASP_FORCE)
                rows.append({"success": r.success, "stage": r.stage.value, "reason": r.reason,
                             "displacement": r.displacement,
                             "seconds": time.perf_counter() - t0})
        finally:
            robot.close()
    return rows


def main(argv=None) -> dict:
    from tqdm import tqdm

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--limit", type=int, default=None, help="first N grasps only (a quick look)")
    ap.add_argument("-o", "--output", default=str(pathlib.Path(__file__).parent / "results"
                                                  / "engines.json"))
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("franky_sim").setLevel(logging.ERROR)
    pairs = grasp_set(args.objects)[:args.limit]
    by_object: dict[str, list[Grasp]] = {}
    for name, g in pairs:
        by_object.setdefault(name, []).append(g)
    print(f"{len(pairs)} grasps on {len(by_object)} objects", file=sys.stderr)
    rows = []
    bar = tqdm(total=2 * len(pairs), disable=not sys.stderr.isatty(), file=sys.stderr)
    t_start = time.perf_counter()
    for name, grasps in by_object.items():
        pb_rows = run_pybullet(name, grasps)
        bar.update(len(grasps))
        mj_rows = run_mujoco(name, grasps)
        bar.update(len(grasps))
        for g, a, b in zip(grasps, pb_rows, mj_rows, strict=True):
            rows.append({"object": name, "grasp": g.friction_mode, "width": g.width,
                         "pose": g.to_dict()["pose"], "pybullet": a, "mujoco": b})
            print(f"{g.friction_mode:34s} w={1000 * g.width:4.0f} mm  pybullet "
                  f"{a['stage']:11s} mujoco {b['stage']:11s}"
                  f"{'' if a['success'] == b['success'] else '  <- disagree'}", file=sys.stderr)
    bar.close()
    n = len(rows)
    same = sum(r["pybullet"]["success"] == r["mujoco"]["success"] for r in rows)
    same_stage = sum(r["pybullet"]["stage"] == r["mujoco"]["stage"] for r in rows)
    both_ran = [r for r in rows if "unreachable" not in (r["pybullet"]["stage"],
                                                          r["mujoco"]["stage"])]
    same_ran = sum(r["pybullet"]["success"] == r["mujoco"]["success"] for r in both_ran)
    t_pb = float(np.mean([r["pybullet"]["seconds"] for r in rows]))
    t_mj = float(np.mean([r["mujoco"]["seconds"] for r in rows]))
    res = {"machine": platform.processor() or platform.machine(),
           "python": platform.python_version(), "grasps": n,
           "held_pybullet": sum(r["pybullet"]["success"] for r in rows),
           "held_mujoco": sum(r["mujoco"]["success"] for r in rows),
           "agreement": same / n, "stage_agreement": same_stage / n,
           "executed_in_both": len(both_ran),
           "agreement_executed": same_ran / max(1, len(both_ran)),
           "trial_seconds_pybullet": t_pb, "trial_seconds_mujoco": t_mj,
           "mujoco_over_pybullet_time": t_mj / t_pb,
           "wall_seconds": time.perf_counter() - t_start,
           "disagreements": [{"grasp": r["grasp"], "pybullet": r["pybullet"]["stage"],
                              "pybullet_reason": r["pybullet"]["reason"],
                              "mujoco": r["mujoco"]["stage"],
                              "mujoco_reason": r["mujoco"]["reason"]}
                             for r in rows if r["pybullet"]["success"] != r["mujoco"]["success"]],
           "trials": rows}
    print(f"grasps: {n}; held: pybullet {res['held_pybullet']}, MuJoCo {res['held_mujoco']}")
    print(f"outcome agreement pybullet vs MuJoCo: {same}/{n} = {100 * res['agreement']:.1f} % "
          f"(target >= 85 %); same failure stage: {100 * res['stage_agreement']:.1f} %")
    print(f"executed in both (reachable in both): {len(both_ran)}, agreement there "
          f"{100 * res['agreement_executed']:.1f} %")
    print(f"mean trial wall time: pybullet {t_pb:.2f} s, MuJoCo via franky-sim {t_mj:.1f} s "
          f"(ratio {t_mj / t_pb:.1f}x, same process)")
    for d in res["disagreements"]:
        print(f"  disagree: {d['grasp']}: pybullet {d['pybullet']} ({d['pybullet_reason']}), "
              f"MuJoCo {d['mujoco']} ({d['mujoco_reason']})")
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    return res


if __name__ == "__main__":
    main()
