"""The ``fgrasp`` command: one sub-command per job, each defined by the package that runs it.

Each module of :data:`COMMAND_MODULES` declares the sub-commands it defines (``COMMANDS``,
a tuple of names) and adds exactly those with ``register(subparsers)``; an option a
sub-command needs is declared by the module that defines the sub-command, never patched
onto it by another. :func:`build_parser` checks both, and a command module that cannot be
imported is an error (:class:`CommandDefinitionError`), not a missing command.

Data goes to stdout, logs and progress to stderr; a user error (a bad input file or
argument, a file that cannot be read or written) exits with status 2 and a one-line message
naming the problem, never a traceback; an unexpected exception (a bug) prints one line and
exits 1 (``-v`` shows its traceback), as does a broken installation (a command module that
does not import).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys

from fgrasp_core.errors import InputError

__all__ = ["main", "build_parser", "flag_for_field", "LIBRARY_FIELD_FLAGS", "COMMAND_MODULES",
           "CommandDefinitionError"]

#: The library's name of a parameter -> the command-line flag that sets it, where the two
#: differ (an error raised by the library names its own parameter; the user typed the flag).
LIBRARY_FIELD_FLAGS = {
    "n_samples": "--samples", "top_k": "--top", "n_materials": "--materials",
    "n_approaches": "--approaches", "n_edges": "--edges", "n_candidates": "--candidates",
    "n_views": "--views", "n_runs": "--runs", "n_seeds": "--seeds",
}

#: The modules that define ``fgrasp``'s sub-commands, in the order ``fgrasp --help`` lists
#: them (each with the sub-commands its ``COMMANDS`` names).
COMMAND_MODULES = (
    "grasp_service.estimate_command",    # estimate (in-process, or --remote)
    "meshing.example_commands",          # example
    "meshing.commands",                  # mesh
    "grasp_service.commands",            # plan
    "grasp_service.grasp_command",       # grasp
    "grasp_service.service_commands",    # serve, compare
    "robot_bridge.commands",             # objects, explore, trial
    "robot_bridge.recordings.commands",  # trace, cloud
    "fgrasp_app.experiment.commands",    # experiment
    "fgrasp_app.demo",                   # demo
)


class CommandDefinitionError(RuntimeError):
    """A command module of :data:`COMMAND_MODULES` cannot be imported, declares no
    ``COMMANDS``/``register``, or its ``register`` added other sub-commands than it
    declares or changed a sub-command another module defines."""


def _version() -> str:
    """Return the installed friction-grasp version (the source tree's when not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("friction-grasp")
    except PackageNotFoundError:
        return "unknown (not installed)"


class _VersionAction(argparse.Action):
    """``--version``: looks the version up only when asked (importlib.metadata is slow)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                         nargs=0, help="show the program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"{parser.prog} {_version()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every package's sub-commands."""
    from fgrasp_core.cli_support import with_examples

    parser = argparse.ArgumentParser(
        prog="fgrasp",
        description="Friction-aware grasp planning: estimate friction maps, mesh, plan, "
                    "serve over zenoh, run trials in pybullet or on hardware.",
        **with_examples("fgrasp example mug -o mug.ply",
                        "fgrasp plan mug.ply --friction estimated --top 5",
                        "fgrasp compare mug.ply --uniform 0.5",
                        "fgrasp demo",
                        note="'fgrasp COMMAND --help' shows each command's options and "
                             "examples."))
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    owner: dict[str, str] = {}
    for name in COMMAND_MODULES:
        module = _command_module(name)
        before = {command: _fingerprint(p) for command, p in sub.choices.items()}
        module.register(sub)
        added = tuple(command for command in sub.choices if command not in before)
        if added != tuple(module.COMMANDS):
            raise CommandDefinitionError(
                f"{name}.register added the sub-commands {list(added)}, but the module "
                f"declares COMMANDS = {list(module.COMMANDS)}")
        for command, fingerprint in before.items():
            if _fingerprint(sub.choices[command]) != fingerprint:
                raise CommandDefinitionError(
                    f"{name}.register changed 'fgrasp {command}', which {owner[command]} "
                    f"defines; the module that defines a sub-command declares all its "
                    f"options")
        owner.update(dict.fromkeys(added, name))
    return parser


def _command_module(name: str):
    """Import the command module ``name``; raise CommandDefinitionError naming it when it
    does not import or lacks ``COMMANDS`` and ``register``."""
    try:
        module = importlib.import_module(name)
    except Exception as exc:  # ImportError, or whatever its own imports raised
        raise CommandDefinitionError(
            f"cannot import the command module {name} ({type(exc).__name__}: "
            f"{' '.join(str(exc).split())}); the fgrasp installation is incomplete or "
            f"broken") from exc
    commands = getattr(module, "COMMANDS", None)
    if not (isinstance(commands, tuple) and commands and callable(getattr(module, "register",
                                                                           None))):
        raise CommandDefinitionError(f"the command module {name} must define COMMANDS (a "
                                     f"tuple of sub-command names) and register(subparsers)")
    return module


def _fingerprint(parser: argparse.ArgumentParser) -> tuple:
    """Return what identifies the options and defaults of ``parser`` and its sub-parsers
    (the actions themselves, by identity), to see whether a later module changed it."""
    nested = tuple(_fingerprint(p) for a in parser._actions
                   if isinstance(a, argparse._SubParsersAction) for p in a.choices.values())
    return (tuple(map(id, parser._actions)), tuple(parser._defaults.items()), nested)


def main(argv: list[str] | None = None) -> int:
    """Run ``fgrasp``; return the process exit status."""
    try:
        parser = build_parser()
    except CommandDefinitionError as exc:
        if {"-v", "--verbose"} & set(sys.argv[1:] if argv is None else argv):
            raise
        print(f"fgrasp: internal error: {exc}", file=sys.stderr)
        return 1
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        status = args.func(args)
    except InputError as exc:
        flag = flag_for_field(parser, args.command, exc.field)
        print(f"fgrasp {args.command}: error: {_one_line(exc, flag)}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file or folder the user named cannot be read or written
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"fgrasp {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"fgrasp {args.command}: error: out of memory (the input is too large for "
              f"this machine)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"fgrasp {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, the traceback only with -v
        if args.verbose:
            raise
        print(f"fgrasp {args.command}: internal error: {type(exc).__name__}: "
              f"{_one_line(exc)} (a bug; run with -v for the traceback)", file=sys.stderr)
        return 1
    return int(status or 0)


def flag_for_field(parser: argparse.ArgumentParser, command: str, field: str) -> str | None:
    """Return the flag of ``fgrasp COMMAND`` that sets the library parameter ``field``.

    ``None`` when the command has no such flag or the flag already is the field's name
    (``--grip-force`` for ``grip_force``), so the message needs no translation.
    """
    flag = LIBRARY_FIELD_FLAGS.get(field)
    if flag is None:
        return None
    for action in parser._actions:  # argparse keeps its sub-parsers only here
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            options = {o for a in action.choices[command]._actions for o in a.option_strings}
            return flag if flag in options else None
    return None


def _one_line(exc: BaseException, flag: str | None = None) -> str:
    """Return the exception's message on one line, at most 2000 characters.

    With ``flag``, the library's parameter name (``exc.field``) is replaced by the flag
    the user typed: ``n_samples must be ...`` reads ``--samples must be ...``.
    """
    from fgrasp_core.errors import clip

    text = " ".join(str(exc).split())
    if flag is not None and flag not in text:
        field = exc.field
        text = (re.sub(rf"\b{re.escape(field)}\b", flag, text) if field in text
                else f"{flag}: {text}")
    return clip(text, 2000)

