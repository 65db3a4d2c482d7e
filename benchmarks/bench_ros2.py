"""Benchmark of the ROS 2 (rmw_zenoh) GraspPlanning front end on loopback.

Figures, all measured in this one process, interleaved round by round so a
loaded machine slows every path alike:
- a ``moveit_msgs/srv/GraspPlanning`` round trip over zenoh (CDR request with
  rmw_zenoh's attachment, ALL_COMPLETE query, CDR response) on a stored ~23.5k-face
  object, p50;
- the service's own ``plan`` query (JSON over zenoh) on the same object with the
  same planner parameters, p50: the baseline of the target;
- in-process ``plan()`` with the same parameters, p50 (for reference).
Target: GraspPlanning p50 <= 1.2 x the service's ``plan`` p50.

Run: ``nice -n 10 .venv/bin/python benchmarks/bench_ros2.py [--rounds N]``; writes
benchmarks/results/ros2.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_service import free_port, object_20k  # noqa: E402

from grasp_service.client import GraspClient, client_config  # noqa: E402
from grasp_service.planner import plan  # noqa: E402
from grasp_service.ros2.cdr import ros2_types  # noqa: E402
from grasp_service.ros2.graph import decode_attachment, encode_attachment  # noqa: E402
from grasp_service.ros2.grasp_planning import REQUEST, RESPONSE  # noqa: E402
from meshing.friction_mesh import FrictionMesh  # noqa: E402

N_SAMPLES, TOP_K = 1000, 10


def grasp_planning_request(types, object_id: str) -> bytes:
    """Return the CDR of a request naming a stored object (no geometry), on a table."""
    def t(name, **kw):
        return types.new(name, **kw)

    zero = t("builtin_interfaces/msg/Time", sec=0, nanosec=0)
    pose = t("geometry_msgs/msg/Pose", position=t("geometry_msgs/msg/Point", x=0.0, y=0.0,
                                                  z=0.0),
             orientation=t("geometry_msgs/msg/Quaternion", x=0.0, y=0.0, z=0.0, w=1.0))
    target = t("moveit_msgs/msg/CollisionObject",
               header=t("std_msgs/msg/Header", stamp=zero, frame_id="world"), pose=pose,
               id=object_id, type=t("object_recognition_msgs/msg/ObjectType", key="", db=""),
               primitives=[], primitive_poses=[], meshes=[], mesh_poses=[], planes=[],
               plane_poses=[], subframe_names=[], subframe_poses=[], operation=0)
    return types.encode(t(REQUEST, group_name="hand", target=target,
                          support_surfaces=["table"], candidate_grasps=[],
                          movable_obstacles=[]), REQUEST)


def ros_call(session, key: str, payload: bytes, seq: int, gid: bytes, types) -> list[float]:
    import zenoh

    out = []
    for r in session.get(key, payload=payload, attachment=encode_attachment(seq, gid),
                         target=zenoh.QueryTarget.ALL_COMPLETE,
                         consolidation=zenoh.ConsolidationMode.NONE, timeout=120):
        if r.ok is None:
            raise RuntimeError(r.err.payload.to_bytes().decode())
        att = decode_attachment(r.ok.attachment.to_bytes())
        assert att.sequence_number == seq, att
        resp = types.decode(r.ok.payload.to_bytes(), RESPONSE)
        if resp.error_code.val != 1:
            raise RuntimeError(resp.error_code.message)
        out = [g.grasp_quality for g in resp.grasps]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=15, help="timed rounds (default 15)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "ros2.json"))
    args = ap.parse_args()
    import zenoh

    from grasp_service.ros2.commands import ZENOH_OVERRIDES
    from grasp_service.ros2.grasp_planning import Ros2Settings
    from grasp_service.ros2.server import Ros2Bridge
    from grasp_service.service import GraspService
    from grasp_service.service_config import ServiceConfig

    mesh = object_20k()
    local_mesh = FrictionMesh.from_ply(mesh.to_ply())
    print(f"object: {mesh.n_faces} faces; {args.rounds} rounds", file=sys.stderr)
    types = ros2_types()
    request = grasp_planning_request(types, "obj20k")
    gid = uuid.uuid4().bytes
    params = dict(friction="estimated", n_samples=N_SAMPLES, top_k=TOP_K, seed=0)
    times: dict[str, list[float]] = {"ros2": [], "service_plan": [], "in_process_plan": []}
    results: dict = {"object_faces": mesh.n_faces, "plan_params": params,
                     "loadavg_start": os.getloadavg()}
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"bench/{uuid.uuid4().hex[:8]}"
    with tempfile.TemporaryDirectory(prefix="fgrasp-bench-") as data:
        config = ServiceConfig(prefix=prefix, listen=(endpoint,), workers=1, data_dir=data,
                               zenoh_overrides=ZENOH_OVERRIDES)
        with GraspService(config) as service, \
                Ros2Bridge(service, Ros2Settings(n_samples=N_SAMPLES, top_k=TOP_K)) as bridge, \
                GraspClient(prefix=prefix, connect=[endpoint], timeout=120) as client:
            session = zenoh.open(client_config([endpoint]))
            try:
                client.put_object("obj20k", mesh)
                # warm-up: the worker's mesh cache, both code paths, the local planner
                q_json = [g["quality"] for g in
                          client.plan(object_id="obj20k", **params)["grasps"]]
                q_ros = ros_call(session, bridge.service_key, request, 0, gid, types)
                q_local = [g.quality for g in plan(local_mesh, support_z=0.0, **params).grasps]
                assert q_ros == q_json == q_local, (q_ros, q_json, q_local)
                runs = {
                    "ros2": lambda i: ros_call(session, bridge.service_key, request, i + 1,
                                               gid, types),
                    "service_plan": lambda i: client.plan(object_id="obj20k", **params),
                    "in_process_plan": lambda i: plan(local_mesh, support_z=0.0, **params),
                }
                names = list(runs)
                for i in range(args.rounds):
                    # each path goes first, second and third equally often
                    for name in names[i % 3:] + names[:i % 3]:
                        t = time.perf_counter()
                        runs[name](i)
                        times[name].append(time.perf_counter() - t)
            finally:
                session.close()
    p50 = {k: 1000 * float(np.median(v)) for k, v in times.items()}
    results.update({
        "rounds": args.rounds,
        "p50_ms": p50,
        "max_ms": {k: 1000 * float(np.max(v)) for k, v in times.items()},
        "ratio_ros2_to_service_plan": p50["ros2"] / p50["service_plan"],
        "ratio_ros2_to_in_process_plan": p50["ros2"] / p50["in_process_plan"],
        "target": 1.2, "loadavg_end": os.getloadavg(),
    })
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"GraspPlanning over zenoh (rmw_zenoh, CDR)  p50 {p50['ros2']:8.1f} ms")
    print(f"service plan over zenoh (JSON)            p50 {p50['service_plan']:8.1f} ms")
    print(f"in-process plan()                         p50 {p50['in_process_plan']:8.1f} ms")
    r = results["ratio_ros2_to_service_plan"]
    print(f"ratio GraspPlanning / service plan  {r:.3f}  (target <= 1.2: "
          f"{'met' if r <= 1.2 else 'NOT met'})")
    print(f"ratio GraspPlanning / in-process plan  "
          f"{results['ratio_ros2_to_in_process_plan']:.3f}")
    print(f"load average {results['loadavg_start'][0]:.1f} -> {results['loadavg_end'][0]:.1f}; "
          f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
