"""``fgrasp mesh``: an estimated point cloud -> a friction mesh PLY."""

from __future__ import annotations

import json
import os
import sys
import time

from fgrasp_core.cli_support import check_output_suffix, with_examples
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import check_output

from .params import MESHING

__all__ = ["COMMANDS", "register", "run_mesh", "mesh_summary"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("mesh",)


def register(subparsers) -> None:
    """Add the ``mesh`` sub-command to the ``fgrasp`` parser."""
    p = subparsers.add_parser(
        "mesh", help="point cloud with per-point mu -> friction mesh PLY",
        description="Poisson reconstruction of an (estimated) point cloud at a depth sized to "
                    "the object and the finger pad, a trim of what Poisson invented where no "
                    "point was seen, a crop to the cloud's bounds, quadric decimation to the "
                    "faces the planner needs, then each face takes mu/mu_var of the nearest "
                    "cloud point. Writes a binary PLY with face properties mu and mu_var "
                    "(MeshLab and Open3D open it).",
        **with_examples("fgrasp mesh est.ply -o mesh.ply",
                        "fgrasp mesh est.ply -o mesh.ply --max-faces 5000 --png mesh.png",
                        "fgrasp mesh est.ply -o mesh.ply --method screened --depth 8",
                        "fgrasp mesh cloud.ply -o mesh.ply --default-mu 0.5   "
                        "# a cloud without mu",
                        note="est.ply comes from 'fgrasp estimate'; plan on mesh.ply with "
                             "'fgrasp plan'."))
    p.add_argument("cloud", help="input PLY point cloud (from 'fgrasp estimate': x y z, "
                                 "optional nx ny nz, mu, mu_var, viewpoint comments)")
    p.add_argument("-o", "--output", required=True, metavar="MESH.ply",
                   help="output friction mesh PLY")
    p.add_argument("--method", choices=("grid", "screened"), default=MESHING.method,
                   help="grid: Poisson solved by FFT on a regular grid (default, fast); "
                        "screened: open3d's screened octree Poisson")
    p.add_argument("--depth", type=int, default=None,
                   help="Poisson octree depth (default: from the object's size and "
                        "--feature-size; 6 for a mug)")
    p.add_argument("--feature-size", type=float, default=MESHING.feature_size, metavar="M",
                   help="smallest detail a grasp needs, the finger pad's contact radius "
                        f"(default {MESHING.feature_size:g} m); sets the automatic depth and "
                        "face count")
    p.add_argument("--max-faces", type=_max_faces, default=MESHING.max_faces, metavar="N",
                   help="decimate to N faces; 'auto' (default: a mean face area of "
                        "feature-size^2 / 4) or 'none'")
    p.add_argument("--trim", type=float, default=None, metavar="Q",
                   help="screened: remove vertices below this quantile of Poisson density "
                        f"(default {MESHING.density_quantile:g})")
    p.add_argument("--max-gap", type=float, default=None, metavar="M",
                   help="grid: remove faces farther than M metres from every point "
                        f"(default {MESHING.max_gap_cells:g} Poisson cells)")
    p.add_argument("--margin", type=float, default=MESHING.crop_margin, metavar="M",
                   help="crop to the cloud's bounds grown by M metres (default "
                        f"{MESHING.crop_margin:g})")
    p.add_argument("--k", type=int, default=None,
                   help="neighbours for normal estimation (default "
                        f"{MESHING.k_normals_view} towards the cameras, "
                        f"{MESHING.k_normals_propagate} for tangent-plane propagation)")
    p.add_argument("--viewpoint", type=float, nargs=3, action="append", default=None,
                   metavar=("X", "Y", "Z"),
                   help="camera centre (m) the cloud was seen from; orients estimated normals "
                        "towards it (repeat for several cameras; default: the viewpoints the "
                        "cloud file carries)")
    p.add_argument("--orient", choices=("auto", "view", "outward", "tangent_plane"),
                   default=MESHING.orient,
                   help="normal signs: view (towards the camera that saw each point), outward "
                        "(tangent-plane propagation, then one global flip), auto (view when "
                        "the cloud carries its viewpoints; default)")
    p.add_argument("--estimate-normals", action="store_true",
                   help="estimate normals even when the cloud has nx/ny/nz")
    p.add_argument("--default-mu", type=float, default=None, metavar="MU",
                   help="friction for every face when the cloud has no 'mu' property")
    p.add_argument("--seed", type=int, default=0, help="seed (normal-orientation jitter)")
    p.add_argument("--png", default=None, metavar="OUT.png",
                   help="also draw the mesh coloured by face mu")
    p.add_argument("--force", action="store_true", help="overwrite existing output files")
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.set_defaults(func=run_mesh)


def _max_faces(text: str):
    if text in ("auto", "none"):
        return None if text == "none" else "auto"
    try:
        return int(text)
    except ValueError:
        raise InputError(f"--max-faces: expected a face count, 'auto' or 'none', got {text!r}",
                         field="max_faces", code="format") from None


def mesh_summary(fmesh, report, timing: dict[str, float]) -> dict:
    """Return the JSON-ready summary of one ``fgrasp mesh`` run."""
    m = fmesh.mesh
    return {
        "vertices": int(len(m.vertices)),
        "faces": int(len(m.faces)),
        "watertight": bool(m.is_watertight),
        "area_m2": float(m.area),
        "bounds": [list(map(float, b)) for b in m.bounds],
        "mu": {"min": float(fmesh.face_mu.min()), "max": float(fmesh.face_mu.max()),
               "mean_area_weighted": float(fmesh.face_mu @ m.area_faces / m.area)},
        "mu_var": {"min": float(fmesh.face_mu_var.min()),
                   "max": float(fmesh.face_mu_var.max())},
        "mu_source": report.mu_source,
        "normals_estimated": report.normals_estimated,
        "points": report.n_points,
        "method": report.method, "depth": report.depth, "cell_m": report.cell,
        "orient": report.orient,
        "faces_removed": {"poisson_total": report.n_faces_poisson,
                          "trim": report.n_faces_trimmed, "crop": report.n_faces_cropped,
                          "clean": report.n_faces_cleaned,
                          "decimate": report.n_faces_decimated},
        "timing": {k: round(v, 6) for k, v in timing.items()},
    }


def _print_table(summary: dict, src: str, out: str, png: str | None) -> None:
    s = summary
    rm = s["faces_removed"]
    normals = "estimated" if s["normals_estimated"] else "from file"
    lines = [
        f"{src} -> {out}",
        f"  points      {s['points']}  (normals {normals}, oriented {s['orient']}, mu from "
        f"{s['mu_source']})",
        f"  poisson     {s['method']}, depth {s['depth']} ({1000 * s['cell_m']:.2f} mm cells)",
        f"  vertices    {s['vertices']}",
        f"  faces       {s['faces']}  (Poisson {rm['poisson_total']}; removed: trim {rm['trim']}, "
        f"crop {rm['crop']}, clean {rm['clean']}, decimate {rm['decimate']})",
        f"  watertight  {'yes' if s['watertight'] else 'no'}",
        f"  mu          {s['mu']['min']:.3f} .. {s['mu']['max']:.3f}  "
        f"(area-weighted mean {s['mu']['mean_area_weighted']:.3f})",
        f"  mu_var      {s['mu_var']['min']:.4g} .. {s['mu_var']['max']:.4g}",
        "  time (s)    " + "  ".join(f"{k} {v:.3f}" for k, v in s["timing"].items()),
    ]
    if png:
        lines.append(f"  picture     {png}")
    print("\n".join(lines))


def run_mesh(args) -> int:
    """Handle ``fgrasp mesh``; return the exit status (InputError propagates)."""
    from friction_model.pointcloud import read_cloud

    from .reconstruct import reconstruct_with_report

    check_output_suffix(args.output, (".ply",), "-o", "a PLY friction mesh")
    check_output_suffix(args.png, (".png",), "--png", "a PNG picture")
    check_output(args.output, force=args.force, option="-o")
    if args.png:
        check_output(args.png, force=args.force, option="--png")
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    cloud = read_cloud(args.cloud)
    timing["read"] = time.perf_counter() - t0
    depth = "auto" if args.depth is None else args.depth
    print(f"fgrasp mesh: {len(cloud)} points from {args.cloud}; {args.method} Poisson at "
          f"depth {depth}", file=sys.stderr)
    fmesh, report = reconstruct_with_report(
        cloud, method=args.method, depth=args.depth, feature_size=args.feature_size,
        max_faces=args.max_faces, density_quantile=args.trim, max_gap=args.max_gap,
        crop_margin=args.margin, default_mu=args.default_mu, k_normals=args.k,
        seed=args.seed, viewpoints=args.viewpoint, orient=args.orient,
        use_cloud_normals=not args.estimate_normals)
    timing.update(report.timing)
    t0 = time.perf_counter()
    try:
        fmesh.to_ply(args.output)
    except OSError as exc:
        raise InputError(f"{args.output}: cannot write ({exc.strerror})", field="output",
                         code="missing") from None
    timing["write"] = time.perf_counter() - t0
    if args.png:
        from .plots import plot_friction_mesh

        t0 = time.perf_counter()
        plot_friction_mesh(fmesh, args.png, title=os.path.basename(args.output))
        timing["png"] = time.perf_counter() - t0
    summary = mesh_summary(fmesh, report, timing)
    summary.update(input=args.cloud, output=args.output, png=args.png)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_table(summary, args.cloud, args.output, args.png)
    return 0
