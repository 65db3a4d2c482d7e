"""``fgrasp demo``: uniform vs estimated friction in seconds, without the simulator.

(``make demo`` runs the whole pipeline instead: ``fgrasp experiment paper --quick``.)
Plans on the bundled two-material mug (rubber band, glazed ceramic body) with
a uniform friction guess and with the friction map, prints the two rankings
side by side - each grasp's quality as planned and as it really is under the
mapped friction - and draws both on the mesh.
"""

from __future__ import annotations

import json
import os
import sys

__all__ = ["COMMANDS", "register", "run_demo"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("demo",)


def register(subparsers) -> None:
    """Add ``demo`` to the ``fgrasp`` sub-commands."""
    from fgrasp_core.cli_support import with_examples
    from grasp_service.params import SAMPLER

    p = subparsers.add_parser(
        "demo", help="plan on the bundled two-material mug: uniform vs estimated friction, "
                     "side by side",
        description="Plan grasps on the bundled mug (rubber band mu 1.0 on glazed ceramic mu "
                    "0.1; 'fgrasp example mug' writes it) once with a uniform friction guess "
                    "and once with the friction map, in a few seconds and without the "
                    "simulator. Prints both rankings with each grasp's quality as planned "
                    "and under the map's friction, and writes OUT/demo_grasps.png and "
                    "OUT/mug.ply. ('make demo' runs the whole pipeline instead: "
                    "'fgrasp experiment paper --quick'.)",
        **with_examples("fgrasp demo", "fgrasp demo --uniform 0.9 -o demo-high",
                        "fgrasp demo --json > demo.json"))
    p.add_argument("-o", "--out", default="demo-out", help="output directory (default demo-out)")
    p.add_argument("--uniform", type=float, default=0.5,
                   help="the uniform friction guess (default 0.5)")
    p.add_argument("--samples", type=int, default=SAMPLER.n_samples,
                   help=f"candidates sampled per mode (default {SAMPLER.n_samples})")
    p.add_argument("--top", type=int, default=SAMPLER.top_k,
                   help=f"grasps per mode (default {SAMPLER.top_k})")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (default 0)")
    p.add_argument("--force", action="store_true",
                   help="write into an output directory that is not empty (replacing "
                        "demo_grasps.png and mug.ply)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON")
    p.set_defaults(func=run_demo)


def _true_quality(mesh, grasp, faces) -> float:
    from grasp_service.quality import ferrari_canny_l1

    return ferrari_canny_l1(grasp.contacts, grasp.normals, mesh.face_mu[faces], mesh.center,
                            mesh.rho)


def run_demo(args) -> int:
    """Handle ``fgrasp demo``."""
    from fgrasp_core.checks import InputError
    from fgrasp_core.fileio import check_output_dir
    from grasp_service.planner import MAX_SAMPLES, plan
    from grasp_service.plots import plot_grasps
    from meshing.examples import two_material_mug

    # the flags by their own names, before anything is written
    for flag, value, hi in (("--samples", args.samples, MAX_SAMPLES), ("--top", args.top, 10_000)):
        if not 1 <= value <= hi:
            raise InputError(f"{flag} must be an integer in [1, {hi}], got {value}",
                             field=flag.lstrip("-"), code="range")
    check_output_dir(args.out, force=args.force, option="-o")
    mesh = two_material_mug()
    modes = (f"uniform:{args.uniform:g}", "estimated")
    rows = {}
    results = {}
    for mode in modes:
        r = plan(mesh, friction=mode, n_samples=args.samples, top_k=args.top, seed=args.seed,
                 progress=True)
        results[mode] = r
        rows[mode] = [{"quality": g.quality,
                       "true_quality": _true_quality(mesh, g, f),
                       "map_mu": mesh.face_mu[f].tolist(), "width": g.width}
                      for g, f in zip(r.grasps, r.contact_faces, strict=True)]
    os.makedirs(args.out, exist_ok=True)  # only now: a failed run leaves no folder
    png = os.path.join(args.out, "demo_grasps.png")
    plot_grasps(mesh, {m: list(results[m].grasps) for m in modes}, png)
    mesh_path = os.path.join(args.out, "mug.ply")
    mesh.to_ply(mesh_path)
    if args.json:
        print(json.dumps({"modes": rows, "rejections": {m: results[m].rejections
                                                         for m in modes},
                          "png": png, "mesh": mesh_path}))
        return 0
    print(f"bundled mug: {mesh.n_faces} faces, rubber band mu=1.0, ceramic body mu=0.1")
    print("quality = Ferrari-Canny L1 as planned; real = the same grasp under the mapped "
          "friction; mu = map friction at the two contacts")
    head = f"{'quality':>8} {'real':>8} {'mu':>9}"
    print(f"{'rank':>4} | {modes[0]:^28} | {modes[1]:^28}")
    print(f"{'':>4} | {head} | {head}")
    for i in range(args.top):
        cells = []
        for m in modes:
            if i < len(rows[m]):
                row = rows[m][i]
                mu = "/".join(f"{v:.1f}" for v in row["map_mu"])
                cells.append(f"{row['quality']:>8.4f} {row['true_quality']:>8.4f} {mu:>9}")
            else:
                cells.append(f"{'-':>8} {'-':>8} {'-':>9}")
        print(f"{i + 1:>4} | {cells[0]} | {cells[1]}")
    high = float(mesh.face_mu.max())
    for m in modes:
        on_rubber = sum(min(r["map_mu"]) >= high for r in rows[m])
        real = [r["true_quality"] for r in rows[m]]
        mean_real = sum(real) / len(real) if real else 0.0
        print(f"{m}: {on_rubber}/{len(rows[m])} top grasps hold the rubber band with both "
              f"fingers; mean real quality {mean_real:.4f}")
        print(f"  {results[m].explain()}")
    sys.stdout.flush()
    print(f"picture: {png}", file=sys.stderr)
    print(f"mesh:    {mesh_path}", file=sys.stderr)
    return 0
