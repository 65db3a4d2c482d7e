"""How ``fgrasp`` is assembled: each command module's declared sub-commands, in order; a
module that does not import, or that changes another module's sub-command, is an error."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fgrasp_app import cli
from fgrasp_app.cli import COMMAND_MODULES, CommandDefinitionError, build_parser, main

ROOT = Path(__file__).resolve().parents[2]

#: The sub-commands the README and ``fgrasp --help`` show, in that order.
FGRASP_COMMANDS = ["estimate", "example", "mesh", "plan", "grasp", "serve", "compare",
                   "objects", "explore", "trial", "trace", "cloud", "experiment", "demo"]


def _subcommands(parser):
    (action,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    return action.choices


def test_every_module_adds_the_commands_it_declares_in_help_order():
    import importlib

    declared = [c for name in COMMAND_MODULES for c in importlib.import_module(name).COMMANDS]
    assert declared == FGRASP_COMMANDS
    assert list(_subcommands(build_parser())) == FGRASP_COMMANDS


def test_estimate_is_one_parser_with_its_remote_options():
    from grasp_service.estimate_command import run_estimate

    args = build_parser().parse_args(["estimate", "c.ply", "t.json", "-o", "e.ply",
                                      "--remote", "--connect", "tcp/127.0.0.1:1",
                                      "--timeout", "5", "--plane-distance", "0.01"])
    assert args.func is run_estimate
    assert (args.remote, args.connect, args.timeout, args.prefix) == (
        True, ["tcp/127.0.0.1:1"], 5.0, "fgrasp/default")
    assert args.plane_distance == 0.01


@pytest.mark.parametrize("module", ["fgrasp_app.demo", "grasp_service.estimate_command"])
def test_a_command_module_that_does_not_import_is_an_error(monkeypatch, capsys, module):
    # `import module` now raises ModuleNotFoundError for the module itself: the case the
    # command line once skipped, dropping the command without a word
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(CommandDefinitionError,
                       match=rf"cannot import the command module {module} \(ModuleNotFoundError"):
        build_parser()
    # the command line says so in one line and exits 1, with no command missing silently
    assert main(["plan", "--help"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"fgrasp: internal error: cannot import the command module {module}")
    assert len(err.splitlines()) == 1
    with pytest.raises(CommandDefinitionError, match=module):  # -v: the traceback
        main(["-v", "demo"])


def _fake_module(tmp_path, monkeypatch, name, body):
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(body))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.setattr(cli, "COMMAND_MODULES", (*COMMAND_MODULES, name))


def test_a_missing_dependency_of_a_command_module_names_the_module(tmp_path, monkeypatch):
    _fake_module(tmp_path, monkeypatch, "fake_commands_dep", """
        import no_such_dependency_zz
        COMMANDS = ("x",)
        def register(subparsers): pass
    """)
    with pytest.raises(CommandDefinitionError,
                       match=r"fake_commands_dep \(ModuleNotFoundError: No module named "
                             r"'no_such_dependency_zz'\)"):
        build_parser()


@pytest.mark.parametrize(("change", "message"), [
    ('subparsers.choices["estimate"].add_argument("--fast", action="store_true")',
     "fake_commands_patch.register changed 'fgrasp estimate', which "
     "grasp_service.estimate_command defines"),
    ('[a for a in subparsers.choices["trace"]._actions if getattr(a, "choices", None)][0]'
     '.choices["from-bag"].set_defaults(func=print)',
     "fake_commands_patch.register changed 'fgrasp trace', which "
     "robot_bridge.recordings.commands defines"),
])
def test_a_module_that_changes_another_modules_command_is_refused(tmp_path, monkeypatch,
                                                                  change, message):
    _fake_module(tmp_path, monkeypatch, "fake_commands_patch",
                 f"COMMANDS = ('extra',)\ndef register(subparsers):\n"
                 f"    subparsers.add_parser('extra')\n    {change}\n")
    with pytest.raises(CommandDefinitionError, match=message):
        build_parser()


@pytest.mark.parametrize(("body", "message"), [
    ("COMMANDS = ('one',)\ndef register(subparsers):\n    subparsers.add_parser('one')\n"
     "    subparsers.add_parser('two')\n",
     r"added the sub-commands \['one', 'two'\], but the module declares COMMANDS = \['one'\]"),
    ("def register(subparsers):\n    subparsers.add_parser('one')\n",
     "must define COMMANDS"),
    ("COMMANDS = ('one',)\n", "must define COMMANDS"),
])
def test_a_module_must_declare_what_it_adds(tmp_path, monkeypatch, body, message):
    _fake_module(tmp_path, monkeypatch, "fake_commands_decl", body)
    with pytest.raises(CommandDefinitionError, match=message):
        build_parser()


def test_python_m_fgrasp_app_runs_the_command():
    # the one check that needs a process: ``python -m fgrasp_app`` (its __main__)
    proc = subprocess.run([sys.executable, "-m", "fgrasp_app", "objects", "validate"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2
    assert proc.stderr == ("fgrasp objects: error: objects validate: give the object FILE to "
                           "check\n")
    assert proc.stdout == ""
