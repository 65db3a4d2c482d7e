"""Benchmark of the zenoh grasp service on loopback.

Figures (each with its baseline measured in this same process):
- ``health`` round trip p50 / p99 (target p50 <= 2 ms);
- ``plan`` on a stored 20k-face object: service p50 vs in-process ``plan`` p50
  (target ratio <= 1.2);
- ``plan`` throughput (requests/s) of one replica with one worker, two replicas
  with one worker each (target >= 1.6x), and one replica with two workers
  (target >= 1.6x).

Run: ``.venv/bin/python benchmarks/bench_service.py [--quick]``; writes
benchmarks/results/service.json. The machine has 2 cores shared with other
work: figures are pessimistic.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from grasp_service.client import GraspClient  # noqa: E402
from grasp_service.planner import plan  # noqa: E402
from meshing.friction_mesh import FrictionMesh  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Replica:
    """One ``fgrasp serve`` process group on a free loopback port."""

    def __init__(self, prefix: str, data_dir: str, workers: int, rid: str,
                 threads: int | None = None):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        cmd = [sys.executable, "-m", "grasp_service.service_commands", "serve", "--listen",
               self.endpoint, "--prefix", prefix, "--workers", str(workers), "--data-dir",
               data_dir, "--replica-id", rid, "--queue", "4", "--json"]
        if threads is not None:
            cmd += ["--threads", str(threads)]
        # its own process group (to stop it with its workers) but this benchmark's session:
        # with Linux's autogroup scheduling every session gets an equal CPU share when the
        # machine is contended, so replicas in sessions of their own would get more CPU
        # than two workers of one replica and the configurations would not compare fairly
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     text=True, process_group=0, cwd=ROOT)
        line = self.proc.stdout.readline()
        if not line:
            self.stop()
            raise RuntimeError("replica did not start")
        self.id = json.loads(line)["replica"]

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(10)


def object_20k() -> FrictionMesh:
    """Return the bundled two-material mug subdivided once (~23.5k faces)."""
    import trimesh

    try:
        from meshing.examples import two_material_mug

        base = two_material_mug()
    except ImportError:
        m = trimesh.creation.icosphere(subdivisions=4, radius=0.04)
        m.apply_translation([0, 0, 0.04])
        mu = np.where(m.triangles_center[:, 2] > 0.05, 1.0, 0.1)
        base = FrictionMesh(m, mu, np.full(len(mu), 0.0025))
    v, f, children = trimesh.remesh.subdivide(base.mesh.vertices, base.mesh.faces,
                                              return_index=True)
    idx = np.empty(len(f), dtype=np.int64)  # parent face of every new face
    for parent, kids in children.items():
        idx[kids] = parent
    return FrictionMesh(trimesh.Trimesh(v, f, process=False), base.face_mu[idx],
                        base.face_mu_var[idx])


def _spin(n: int) -> float:
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t


def free_cores(n: int = 3_000_000) -> float:
    """Return how many cores' worth of CPU two busy processes get now, relative to one
    (2.0 on an idle 2-core machine; less while other work shares it)."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(2) as pool:
        pool.map(_spin, [1000, 1000])
        t = time.perf_counter()
        pool.map(_spin, [n])
        one = time.perf_counter() - t
        t = time.perf_counter()
        pool.map(_spin, [n, n])
        two = time.perf_counter() - t
    return 2.0 * one / two


def pct(values, q) -> float:
    return float(np.percentile(np.asarray(values) * 1000.0, q))


def throughput(client: GraspClient, n_requests: int, threads: int, params: dict) -> dict:
    """Return requests/s of ``n_requests`` plans sent from ``threads`` threads."""
    todo = list(range(n_requests))
    lock = threading.Lock()
    lat, by = [], {}
    errors = []

    def run():
        while True:
            with lock:
                if not todo:
                    return
                todo.pop()
            t = time.perf_counter()
            try:
                r = client.plan(**params)
            except Exception as exc:
                errors.append(repr(exc))
                continue
            with lock:
                lat.append(time.perf_counter() - t)
                by[r["replica"]] = by.get(r["replica"], 0) + 1

    t0 = time.perf_counter()
    ts = [threading.Thread(target=run) for _ in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    elapsed = time.perf_counter() - t0
    return {"requests": len(lat), "errors": errors[:3], "seconds": elapsed,
            "throughput_rps": len(lat) / elapsed, "p50_ms": pct(lat, 50), "p99_ms": pct(lat, 99),
            "by_replica": by}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "service.json"))
    args = ap.parse_args()
    n_health = 200 if args.quick else 1000
    n_plan = 5 if args.quick else 15
    n_tp = 12 if args.quick else 32

    mesh = object_20k()
    print(f"object: {mesh.n_faces} faces", file=sys.stderr)
    params = dict(friction="estimated", n_samples=1000, top_k=10, seed=0)
    tp_params = dict(object_id="obj20k", friction="estimated", n_samples=400, top_k=5, seed=0)
    results: dict = {"object_faces": mesh.n_faces, "plan_params": params,
                     "throughput_params": tp_params, "loadavg_start": os.getloadavg()}

    # in-process baseline: the same planner on the same (PLY round-tripped) mesh
    local_mesh = FrictionMesh.from_ply(mesh.to_ply())
    plan(local_mesh, **params)
    local, remote = [], []

    data = tempfile.mkdtemp(prefix="fgrasp-bench-")
    prefix = f"bench/{uuid.uuid4().hex[:8]}"
    reps: list[Replica] = []
    try:
        reps.append(Replica(prefix, data, 1, "r1"))
        with GraspClient(prefix=prefix, connect=[reps[0].endpoint], timeout=120) as c:
            c.put_object("obj20k", mesh)
            for _ in range(20):
                c.health()
            h = []
            for _ in range(n_health):
                t = time.perf_counter()
                c.health()
                h.append(time.perf_counter() - t)
            c.plan(object_id="obj20k", **params)  # warm the worker's mesh cache
            # interleaved, so both see the same load from whatever else runs on the machine
            for _ in range(n_plan):
                t = time.perf_counter()
                plan(local_mesh, **params)
                local.append(time.perf_counter() - t)
                t = time.perf_counter()
                c.plan(object_id="obj20k", **params)
                remote.append(time.perf_counter() - t)
        results["health"] = {"n": n_health, "p50_ms": pct(h, 50), "p99_ms": pct(h, 99),
                             "target_p50_ms": 2.0}
        results["plan_20k"] = {"n": n_plan, "in_process_p50_ms": pct(local, 50),
                               "in_process_p99_ms": pct(local, 99),
                               "service_p50_ms": pct(remote, 50),
                               "service_p99_ms": pct(remote, 99),
                               "ratio_p50": pct(remote, 50) / pct(local, 50), "target": 1.2}

        # throughput: every configuration up at once (idle replicas cost nothing), measured
        # in alternating rounds so that load from other work on the machine hits all alike
        configs = {"one_replica_one_worker_all_threads": [("r1", 1, None)],
                   "one_replica_one_worker": [("s1", 1, 1)],
                   "two_replicas_one_worker_each": [("d1", 1, 1), ("d2", 1, 1)],
                   "one_replica_two_workers": [("w2", 2, 1)]}
        clients = {}
        for name, members in configs.items():
            pfx = f"{prefix}/{name}"
            group = [reps[0]] if name.endswith("all_threads") else []
            if not group:
                for rid, workers, threads in members:
                    group.append(Replica(pfx, data, workers, rid, threads=threads))
                    reps.append(group[-1])
                clients[name] = GraspClient(prefix=pfx, connect=[r.endpoint for r in group],
                                            timeout=120)
            else:
                clients[name] = GraspClient(prefix=prefix, connect=[reps[0].endpoint],
                                            timeout=120)
        for name, c in clients.items():
            while len(c.replicas()) < len(configs[name]):
                time.sleep(0.05)
            for _ in range(4):  # every worker loads the object once before timing
                c.plan(**tp_params)
        runs: dict[str, list] = {name: [] for name in configs}
        rounds = 2 if args.quick else 4
        calibration = []
        for _ in range(rounds):
            calibration.append(free_cores())  # what two processes get right now
            for name, c in clients.items():
                runs[name].append(throughput(c, n_tp // rounds * 2, 4, tp_params))
        for c in clients.values():
            c.close()
    finally:
        for r in reps:
            r.stop()
    tp = {}
    for name, rs in runs.items():
        n = sum(r["requests"] for r in rs)
        sec = sum(r["seconds"] for r in rs)
        tp[name] = {"requests": n, "seconds": sec, "throughput_rps": n / sec,
                    "p50_ms": float(np.median([r["p50_ms"] for r in rs])),
                    "p99_ms": float(max(r["p99_ms"] for r in rs)),
                    "rounds_rps": [r["throughput_rps"] for r in rs],
                    "errors": [e for r in rs for e in r["errors"]][:3],
                    "by_replica": {k: sum(r["by_replica"].get(k, 0) for r in rs)
                                   for k in {k for r in rs for k in r["by_replica"]}}}
    tp_ref, tp1 = tp["one_replica_one_worker_all_threads"], tp["one_replica_one_worker"]
    tp2, tpw = tp["two_replicas_one_worker_each"], tp["one_replica_two_workers"]
    cores = float(np.mean(calibration))
    results["loadavg_end"] = os.getloadavg()
    results["throughput"] = {
        "one_replica_one_worker": tp1, "two_replicas_one_worker_each": tp2,
        "one_replica_two_workers": tpw, "one_replica_one_worker_all_threads": tp_ref,
        "threads_per_worker": 1, "free_cores_measured": cores,
        "free_cores_per_round": calibration,
        "ratio_two_replicas": tp2["throughput_rps"] / tp1["throughput_rps"],
        "ratio_two_workers": tpw["throughput_rps"] / tp1["throughput_rps"], "target": 1.6}

    hr, pr, t = results["health"], results["plan_20k"], results["throughput"]
    print(f"health round trip: p50 {hr['p50_ms']:.3f} ms, p99 {hr['p99_ms']:.3f} ms "
          f"(target p50 <= 2 ms)")
    print(f"plan, stored {mesh.n_faces}-face object, {params['n_samples']} samples: service p50 "
          f"{pr['service_p50_ms']:.1f} ms (p99 {pr['service_p99_ms']:.1f}), in-process p50 "
          f"{pr['in_process_p50_ms']:.1f} ms (p99 {pr['in_process_p99_ms']:.1f}); ratio "
          f"{pr['ratio_p50']:.3f} (target <= 1.2)")
    for name in ("one_replica_one_worker_all_threads", "one_replica_one_worker",
                 "two_replicas_one_worker_each", "one_replica_two_workers"):
        x = t[name]
        print(f"throughput {name}: {x['throughput_rps']:.2f} plans/s (p50 {x['p50_ms']:.0f} ms, "
              f"p99 {x['p99_ms']:.0f} ms, by replica {x['by_replica']}, errors {x['errors']})")
    print(f"throughput ratio (single-threaded workers) two replicas / one: "
          f"{t['ratio_two_replicas']:.2f}; two workers / one: {t['ratio_two_workers']:.2f} "
          f"(target >= 1.6)")
    print(f"load average at start / end: {results['loadavg_start'][0]:.2f} / "
          f"{results['loadavg_end'][0]:.2f} (on 2 cores)")
    print(f"CPU two busy processes of this session got, measured before each round: "
          f"{cores:.2f}x one process (2.0 on an idle 2-core machine; other work lowers it and "
          f"caps both ratios): scaling efficiency two replicas "
          f"{t['ratio_two_replicas'] / cores:.2f}, two workers "
          f"{t['ratio_two_workers'] / cores:.2f}")
    ref = t["one_replica_one_worker_all_threads"]["throughput_rps"]
    print(f"against one worker using every core: two replicas "
          f"{t['two_replicas_one_worker_each']['throughput_rps'] / ref:.2f}x, two workers "
          f"{t['one_replica_two_workers']['throughput_rps'] / ref:.2f}x")
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as fh:
        json.dump(results, fh, indent=1)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
