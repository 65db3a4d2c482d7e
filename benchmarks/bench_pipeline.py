"""Benchmark of the main job: scene cloud + stroke -> ranked grasps, per stage, new vs old settings.

The simulated yellow mug (seed 0): its 3-view scene cloud (~450k points) and one
stroke. Measured in one process, so every figure has its baseline beside it on
the same (shared, loaded) machine:

- baseline: open3d's depth-8 screened Poisson alone on the mug's own points (the
  ~12k object points of the same cloud, with their normals), the reference of
  the speed targets;
- in-process, per stage: estimate, mesh, plan, with the new settings (FFT Poisson
  at a depth sized to the object and the finger pad, decimated, normals towards
  the cameras; planning structures cached) and with the old ones (screened
  Poisson at depth 8, tangent-plane normals, no decimation, no cache);
- the command line, start-up included: ``fgrasp grasp`` against the three
  commands of before (``fgrasp estimate``, ``fgrasp mesh`` with the old settings,
  ``fgrasp plan``);
- over zenoh: ``fgrasp grasp --remote`` and ``GraspClient.grasp`` against a
  loopback service started here (2 workers, warmed by one request);
- start-up: ``fgrasp --help`` against ``python -c "import numpy"``;
- the floor of a cold process: a bare interpreter importing only the
  third-party modules ``fgrasp grasp`` loads (numpy, scipy.spatial,
  scipy.optimize, scipy.sparse, trimesh, fcl, embreex, fast_simplification),
  plus the in-process work with the new settings. What ``fgrasp grasp`` adds
  to it is our own start-up (argument parsing, our modules, reading, output).

Targets: ``fgrasp grasp`` under 0.5x the depth-8 Poisson; ``--remote`` within
1.1x of it. Writes benchmarks/results/pipeline.json.

Run:  .venv/bin/python benchmarks/bench_pipeline.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

RESULTS = os.path.join(ROOT, "benchmarks", "results", "pipeline.json")
FGRASP = [sys.executable, "-m", "fgrasp_app"]


def _median(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def _run(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   env={**os.environ, "PYTHONPATH": ROOT})
    return time.perf_counter() - t0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def scene(tmp: str) -> tuple[str, str]:
    """Write the mug's scene cloud and stroke; return their paths."""
    from robot_bridge.objects.strokes import hand_placed_stroke
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    with PybulletBackend("yellow_mug", seed=0) as robot:
        T = robot.object_pose()
        cloud = robot.capture(3)
        start, end, press = hand_placed_stroke(robot.spec, T)
        trace = robot.explore(start, end, press_direction=press)
    cloud_path, trace_path = os.path.join(tmp, "cloud.ply"), os.path.join(tmp, "trace.json")
    cloud.to_ply(cloud_path)
    with open(trace_path, "w") as fh:
        json.dump(trace.to_dict(), fh)
    return cloud_path, trace_path


def poisson_baseline(estimated, repeats: int) -> tuple[float, int]:
    """Return (median s, faces) of open3d's depth-8 screened Poisson on the object points."""
    import open3d as o3d

    from meshing.normals import estimate_normals

    xyz = estimated.cloud.xyz
    normals = estimate_normals(xyz, orient="outward")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    pcd.normals = o3d.utility.Vector3dVector(normals)

    def run():
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            return o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
                pcd, depth=8, n_threads=1)[0]
    t, mesh = _median(run, repeats)
    return t, len(mesh.triangles)


def in_process(cloud, trace, repeats: int) -> dict:
    """Per-stage seconds (median of ``repeats``) with the new and the old settings."""
    from friction_model.pipeline import estimate_friction
    from grasp_service.planner import plan
    from grasp_service.planning_cache import PLANNING_CACHE
    from meshing.reconstruct import LEGACY_OPTIONS, reconstruct_with_report

    out = {}
    t_est, (est, _) = _median(lambda: estimate_friction(cloud, trace, seed=0), repeats)
    for label, mesh_kw, cache in (("new", {}, PLANNING_CACHE), ("old", LEGACY_OPTIONS, None)):
        t_mesh, (fm, rep) = _median(lambda kw=mesh_kw: reconstruct_with_report(est, **kw),
                                    repeats)
        PLANNING_CACHE.clear()
        t_first = time.perf_counter()
        res = plan(fm, friction="lcb:2", top_k=5, cache=cache)
        t_first = time.perf_counter() - t_first
        t_plan, res = _median(lambda f=fm, c=cache: plan(f, friction="lcb:2", top_k=5,
                                                          cache=c), repeats)
        out[label] = {"estimate_s": t_est, "mesh_s": t_mesh, "plan_first_s": t_first,
                      "plan_s": t_plan, "total_s": t_est + t_mesh + t_first,
                      "faces": fm.n_faces, "depth": rep.depth, "method": rep.method,
                      "mesh_stages_s": {k: round(v, 4) for k, v in rep.timing.items()},
                      "plan_stages_s": {k: round(v, 4) for k, v in res.timing.items()},
                      "n_valid": res.n_valid, "best_quality": res.grasps[0].quality
                      if res.grasps else 0.0}
    return out


#: The third-party modules ``fgrasp grasp`` imports (checked against sys.modules after a run).
FLOOR_IMPORTS = "import numpy, scipy.spatial, scipy.optimize, scipy.sparse, trimesh, fcl, " \
                "embreex, fast_simplification"


def command_line(cloud_path: str, trace_path: str, tmp: str, repeats: int) -> dict:
    est, mesh = os.path.join(tmp, "est.ply"), os.path.join(tmp, "mesh.ply")

    def three():
        t = _run([*FGRASP, "estimate", cloud_path, trace_path, "-o", est, "--force"])
        t += _run([*FGRASP, "mesh", est, "-o", mesh, "--force", "--method", "screened",
                   "--depth", "8", "--max-faces", "none", "--orient", "outward"])
        return t + _run([*FGRASP, "plan", mesh, "--friction", "lcb:2", "--top", "5"])
    grasp = [*FGRASP, "grasp", cloud_path, trace_path, "--top", "5", "--json"]
    # interleaved, so a change of the machine's load hits both sides of a ratio alike
    helps, numpys, floors = [], [], []
    for _ in range(max(repeats, 5)):
        helps.append(_run([*FGRASP, "--help"]))
        numpys.append(_run([sys.executable, "-c", "import numpy"]))
        floors.append(_run([sys.executable, "-c", FLOOR_IMPORTS]))
    return {"grasp_s": float(np.median([_run(grasp) for _ in range(repeats)])),
            "third_party_imports_s": float(np.median(floors)),
            "three_commands_old_s": float(np.median([three() for _ in range(repeats)])),
            "help_s": float(np.median(helps)), "import_numpy_s": float(np.median(numpys))}


def over_zenoh(cloud_path: str, trace_path: str, tmp: str, repeats: int) -> dict:
    from friction_model.haptics import read_trace
    from grasp_service.client import GraspClient
    from grasp_service.service import GraspService
    from grasp_service.service_config import ServiceConfig

    port = _free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    prefix = f"bench/{os.getpid()}"
    cfg = ServiceConfig(prefix=prefix, listen=(endpoint,), workers=2,
                        data_dir=os.path.join(tmp, "data"))
    with GraspService(cfg), GraspClient(prefix=prefix, connect=[endpoint],
                                                timeout=120) as client:
        trace = read_trace(trace_path)
        with open(cloud_path, "rb") as fh:
            ply = fh.read()
        client.grasp(ply, trace)                                      # warm the workers
        client.grasp(ply, trace)
        t_client, reply = _median(lambda: client.grasp(ply, trace), repeats)
        local = [*FGRASP, "grasp", cloud_path, trace_path, "--top", "5", "--json"]
        cmd = [*local, "--remote", "--connect", endpoint, "--prefix", prefix]
        # the local command interleaved with the remote one: their ratio on the same load
        t_local, t_remote = [], []
        for _ in range(max(repeats, 5)):
            t_remote.append(_run(cmd))
            t_local.append(_run(local))
        t_cli = float(np.median(t_remote))
    return {"client_grasp_s": t_client, "cli_remote_s": t_cli,
            "cli_local_interleaved_s": float(np.median(t_local)),
            "worker_timing_s": reply.header.get("timing"),
            "service_timing_s": reply.header.get("service_timing")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    from friction_model.haptics import read_trace
    from friction_model.pipeline import estimate_friction
    from friction_model.pointcloud import read_cloud

    r = args.repeats
    with tempfile.TemporaryDirectory() as tmp:
        print("simulating the mug's scene ...", file=sys.stderr)
        cloud_path, trace_path = scene(tmp)
        cloud, trace = read_cloud(cloud_path), read_trace(trace_path)
        est, _ = estimate_friction(cloud, trace, seed=0)
        print("baseline: depth-8 screened Poisson ...", file=sys.stderr)
        t_poisson, faces_poisson = poisson_baseline(est, r)
        print("in-process stages ...", file=sys.stderr)
        stages = in_process(cloud, trace, r)
        print("command line ...", file=sys.stderr)
        cli = command_line(cloud_path, trace_path, tmp, r)
        print("over zenoh ...", file=sys.stderr)
        zen = over_zenoh(cloud_path, trace_path, tmp, r)
        t_poisson_after, _ = poisson_baseline(est, r)     # the load may have changed
    base = 0.5 * (t_poisson + t_poisson_after)
    ratios = {
        "fgrasp_grasp_over_poisson_d8": cli["grasp_s"] / base,
        "three_old_commands_over_poisson_d8": cli["three_commands_old_s"] / base,
        "remote_cli_over_local_cli": zen["cli_remote_s"] / zen["cli_local_interleaved_s"],
        "remote_cli_over_poisson_d8": zen["cli_remote_s"] / base,
        "in_process_new_over_old": stages["new"]["total_s"] / stages["old"]["total_s"],
        "mesh_new_over_old": stages["new"]["mesh_s"] / stages["old"]["mesh_s"],
        "plan_cached_over_uncached_old": stages["new"]["plan_s"] / stages["old"]["plan_s"],
        "help_over_import_numpy": cli["help_s"] / cli["import_numpy_s"],
        # the least a cold ``fgrasp grasp`` could take: its imports plus its work
        "floor_over_poisson_d8": (cli["third_party_imports_s"] + stages["new"]["total_s"]) / base,
        "third_party_imports_over_poisson_d8": cli["third_party_imports_s"] / base,
    }
    targets = {"fgrasp grasp < 0.5x depth-8 Poisson": ratios["fgrasp_grasp_over_poisson_d8"] < 0.5,
               "fgrasp grasp --remote <= 1.1x fgrasp grasp":
                   ratios["remote_cli_over_local_cli"] <= 1.1}
    load = os.getloadavg()
    result = {"benchmark": "cloud + stroke -> grasps (the simulated yellow mug, seed 0)",
              "command": "python benchmarks/bench_pipeline.py",
              "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                          "load_average_1_5_15": [round(x, 2) for x in load],
                          "note": "2 cores shared with other jobs: compare ratios"},
              "object_points": len(est), "scene_points": len(cloud),
              "poisson_d8_s": {"before": t_poisson, "after": t_poisson_after,
                               "faces": faces_poisson},
              "in_process": stages, "command_line": cli, "zenoh": zen,
              "ratios": {k: round(v, 3) for k, v in ratios.items()},
              "targets_met": targets}
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(result, fh, indent=2)
    n, o = stages["new"], stages["old"]
    print(f"load average {load[0]:.1f} on {os.cpu_count()} cores; {len(est)} object points of "
          f"{len(cloud)}")
    print(f"baseline  open3d screened Poisson depth 8: {base:.3f} s ({faces_poisson} faces)")
    for label, s in (("new", n), ("old", o)):
        print(f"{label:>4} in-process: estimate {s['estimate_s']:.3f}  mesh {s['mesh_s']:.3f} "
              f"({s['faces']} faces, {s['method']} d{s['depth']})  plan first "
              f"{s['plan_first_s']:.3f} / again {s['plan_s']:.3f}  total {s['total_s']:.3f} s")
    print(f"command line: fgrasp grasp {cli['grasp_s']:.3f} s; old estimate+mesh+plan "
          f"{cli['three_commands_old_s']:.3f} s; --help {cli['help_s']:.3f} s vs import numpy "
          f"{cli['import_numpy_s']:.3f} s")
    print(f"floor of a cold process: third-party imports {cli['third_party_imports_s']:.3f} s "
          f"+ in-process work {n['total_s']:.3f} s = "
          f"{cli['third_party_imports_s'] + n['total_s']:.3f} s")
    print(f"zenoh: fgrasp grasp --remote {zen['cli_remote_s']:.3f} s (local, interleaved with "
          f"it: {zen['cli_local_interleaved_s']:.3f} s); GraspClient.grasp "
          f"{zen['client_grasp_s']:.3f} s")
    for k, v in ratios.items():
        print(f"  {k:<36} {v:.3f}")
    for k, ok in targets.items():
        print(f"  target {k}: {'met' if ok else 'NOT met'}")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
