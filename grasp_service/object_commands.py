"""``fgrasp objects put|get|list|delete ... --remote``: the service's object store.

A stored object is a friction mesh kept by every replica under an id
(:mod:`grasp_service.store`), so ``fgrasp plan --object-id ID --remote`` and
``compare`` can plan it without sending the mesh each time. These actions
share the ``objects`` sub-command with the object library (registered by
:mod:`robot_bridge.commands`, which calls :func:`add_store_arguments` and hands
the four actions to :func:`run_store_action`).
"""

from __future__ import annotations

import json
import os
import sys
import time

from fgrasp_core.cli_support import check_output_suffix
from fgrasp_core.errors import InputError
from fgrasp_core.fileio import check_output

__all__ = ["STORE_ACTIONS", "add_store_arguments", "run_store_action", "STORE_EXAMPLES"]

#: The actions on the service's store (the first positional of ``fgrasp objects``).
STORE_ACTIONS = ("put", "get", "list", "delete")
#: Lines for the ``objects`` command's --help examples.
STORE_EXAMPLES = ("fgrasp objects put mug mug.ply --remote   # store mug.ply as 'mug'",
                  "fgrasp objects list --remote",
                  "fgrasp objects get mug -o copy.ply --remote",
                  "fgrasp objects delete mug --remote")


def add_store_arguments(p) -> None:
    """Add the options of the store actions to the ``objects`` parser ``p``."""
    from .service_commands import DEFAULT_ENDPOINT_HELP

    g = p.add_argument_group("the service's object store (put, get, list, delete)")
    g.add_argument("--remote", action="store_true",
                   help="act on a running fgrasp service's store (required by the actions)")
    g.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                   help=f"zenoh endpoint of the service (repeatable; default "
                        f"{DEFAULT_ENDPOINT_HELP})")
    g.add_argument("--prefix", default="fgrasp/default",
                   help="service key prefix (default fgrasp/default)")
    g.add_argument("--config", default=None, metavar="ZENOH.json5",
                   help="zenoh config file for the client session")
    g.add_argument("--timeout", type=float, default=30.0,
                   help="seconds to wait for the service (default 30)")
    g.add_argument("-o", "--output", default=None, metavar="MESH.ply",
                   help="get: write the stored mesh here")
    g.add_argument("--force", action="store_true", help="get: overwrite MESH.ply")
    g.add_argument("--default-mu", type=float, default=None, metavar="MU",
                   help="put: friction of every face when the PLY has no 'mu' property")


def _usage(action: str) -> str:
    return {"put": "fgrasp objects put ID MESH.ply --remote",
            "get": "fgrasp objects get ID [-o MESH.ply] --remote",
            "list": "fgrasp objects list --remote",
            "delete": "fgrasp objects delete ID --remote"}[action]


def _check(args) -> None:
    action = args.name
    if not args.remote:
        raise InputError(f"objects {action}: the store is the service's; add --remote (usage: "
                         f"{_usage(action)})", field="remote", code="missing")
    wants = {"put": (True, True), "get": (True, False), "list": (False, False),
             "delete": (True, False)}[action]
    for (need, value, what) in ((wants[0], args.file, "ID"), (wants[1], args.path, "MESH.ply")):
        if need and not value:
            raise InputError(f"objects {action}: give {what} (usage: {_usage(action)})",
                             field="file" if what == "ID" else "path", code="missing")
        if not need and value:
            raise InputError(f"objects {action}: unexpected argument {value!r} (usage: "
                             f"{_usage(action)})", field="file", code="format")
    if args.output is not None and action != "get":
        raise InputError(f"objects {action}: -o is for 'get' only", field="output",
                         code="format")
    if args.default_mu is not None and action != "put":
        raise InputError(f"objects {action}: --default-mu is for 'put' only",
                         field="default_mu", code="format")
    if action == "put":
        if not os.path.isfile(args.path):
            raise InputError(f"objects put: {args.path}: no such file", field="path",
                             code="missing")
        check_output_suffix(args.path, (".ply",), "MESH", "a PLY friction mesh")
    if action == "get" and args.output:
        check_output_suffix(args.output, (".ply",), "-o", "a PLY friction mesh")
        check_output(args.output, force=args.force, option="-o")


def _info_line(info: dict) -> str:
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(info.get("mtime", 0)))
    return (f"{info['id']:<24} {info.get('n_faces', 0):>8} faces {info.get('bytes', 0):>10} "
            f"bytes  {when}")


def run_store_action(args) -> int:
    """Handle ``fgrasp objects put|get|list|delete --remote``; return the exit status
    (0; 1 when the service is busy, timed out or unreachable; request errors such
    as an unknown id raise InputError, exit 2)."""
    from fgrasp_core.fileio import atomic_write
    from meshing.friction_mesh import FrictionMesh

    from .schema import ServiceError
    from .service_commands import make_client, service_failure
    from .store import check_object_id

    _check(args)
    action = args.name
    if action != "list":
        check_object_id(args.file, "ID")
    mesh = None
    if action == "put":  # read and check the mesh here: a bad file fails before connecting
        mesh = FrictionMesh.from_ply(args.path, default_mu=args.default_mu)
    try:
        with make_client(args) as client:
            if action in ("put", "delete"):  # each replica keeps its own store: reach all
                client.settle()
            if action == "put":
                doc = client.put_object(args.file, mesh)
                line = (f"stored {args.path} as {doc.get('id', args.file)!r} "
                        f"({doc.get('n_faces')} faces) on {', '.join(doc['stored_on'])}")
            elif action == "list":
                doc = {"objects": client.objects()}
                line = "\n".join([_info_line(o) for o in doc["objects"]]
                                 or ["no objects stored"])
            elif action == "get":
                blob = client.get_object_bytes(args.file)
                doc = dict(blob.header)
                if args.output:
                    atomic_write(args.output, blob.data)
                    doc["output"] = args.output
                line = _info_line({"id": args.file, **doc}) + (
                    f"\nwrote {args.output}" if args.output else "")
            else:
                doc = {"id": args.file, "deleted_on": client.delete_object(args.file)}
                line = f"deleted {args.file!r} from {', '.join(doc['deleted_on'])}"
    except ServiceError as exc:
        return service_failure(f"objects {action}", exc)
    if args.json:
        print(json.dumps(doc))
    else:
        print(line)
    sys.stdout.flush()
    return 0
