"""``fgrasp example mug -o mug.ply``: write a bundled friction mesh to start from.

The examples are built by :mod:`meshing.examples` (deterministic, the same bytes
on every call), so nothing binary is kept in the repository and the file a
new user plans on is the one the tests and ``fgrasp demo`` use.
"""

from __future__ import annotations

import json

from fgrasp_core.cli_support import check_output_suffix, with_examples
from fgrasp_core.fileio import check_output

__all__ = ["COMMANDS", "register", "run_example", "EXAMPLES"]

#: The sub-commands :func:`register` adds.
COMMANDS = ("example",)

#: Example name -> (builder in meshing.examples, one line saying what it is).
EXAMPLES = {
    "mug": ("two_material_mug",
            "a 68 mm mug-like cup (no handle) standing on z = 0: a rubber band "
            "(mu 1.0) round a glazed ceramic body (mu 0.1), face SD 0.05"),
}


def register(subparsers) -> None:
    """Add ``example`` to the ``fgrasp`` sub-commands."""
    p = subparsers.add_parser(
        "example", help="write a bundled friction mesh (PLY) to plan on",
        description="Write one of the bundled friction meshes: a PLY whose faces carry mu "
                    "and mu_var, ready for 'fgrasp plan', 'fgrasp compare' and the "
                    "service's object store. " + " ".join(
                        f"{name}: {text}." for name, (_, text) in EXAMPLES.items()),
        **with_examples("fgrasp example mug -o mug.ply",
                        "fgrasp plan mug.ply --friction estimated --top 5",
                        "fgrasp objects put mug mug.ply --remote   # store it on the service"))
    p.add_argument("name", choices=sorted(EXAMPLES), help="which example")
    p.add_argument("-o", "--output", required=True, metavar="MESH.ply",
                   help="friction mesh PLY to write")
    p.add_argument("--force", action="store_true", help="overwrite MESH.ply if it exists")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(func=run_example)


def run_example(args) -> int:
    """Handle ``fgrasp example``: write the mesh, print one line (or JSON) about it."""
    from . import examples

    check_output_suffix(args.output, (".ply",), "-o", "a PLY friction mesh")
    check_output(args.output, force=args.force, option="-o")
    builder, text = EXAMPLES[args.name]
    mesh = getattr(examples, builder)()
    mesh.to_ply(args.output)
    doc = {"name": args.name, "output": args.output, "faces": int(mesh.n_faces),
           "mu": sorted({round(float(v), 6) for v in mesh.face_mu}), "description": text}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{args.output}: {args.name}, {mesh.n_faces} faces; {text}")
    return 0
