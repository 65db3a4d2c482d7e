"""What every ``fgrasp`` command keeps: a description, examples in --help that parse,
help on every option, ``--version``, no tracker numbers in help or code."""

import argparse
import re
import shlex
from pathlib import Path

import pytest

from fgrasp_app.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("friction_model", "meshing", "grasp_service", "robot_bridge", "benchmarks", "tests")


def _subparsers():
    """The parser and every (sub-)command under it, by its words: ``{"plan": ...,
    "cloud from-bag": ...}``."""
    parser = build_parser()
    found = {}

    def walk(prefix, p):
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    found[f"{prefix}{name}"] = sp
                    walk(f"{prefix}{name} ", sp)

    walk("", parser)
    return parser, found


def _examples(text: str) -> list[str]:
    """The command lines under 'examples:' in an epilog."""
    block = text.split("examples:\n", 1)[1].split("\n\n", 1)[0]
    return [ln.strip() for ln in block.splitlines() if ln.strip()]


def _argv(example: str) -> list[str]:
    """An example line as fgrasp's argv: the comment and a trailing '&' or redirection cut."""
    words = shlex.split(example, comments=True)
    for stop in ("&", ">", "|"):
        if stop in words:
            words = words[:words.index(stop)]
    assert words[0] == "fgrasp", example
    return words[1:]


def test_every_command_has_a_description_and_examples_that_parse():
    parser, commands = _subparsers()
    assert commands, "no sub-commands registered"
    for name, sp in commands.items():
        assert len(sp.description or "") > 40, name
        assert "examples:\n" in (sp.epilog or ""), name
        examples = _examples(sp.epilog)
        assert examples, name
        words = name.split()
        assert any(_argv(e)[:len(words)] == words for e in examples
                   if e.startswith("fgrasp ")), name
        for e in examples:
            if not e.startswith("fgrasp "):
                continue
            args = parser.parse_args(_argv(e))  # an example that drifted from the options fails
            assert callable(args.func), e
        # the examples keep their line breaks in the rendered help
        rendered = sp.format_help()
        for e in examples:
            assert f"  {e}" in rendered, (name, e)


def test_top_level_help_has_examples_and_version(capsys):
    parser, _ = _subparsers()
    for e in _examples(parser.epilog):
        parser.parse_args(_argv(e))
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert re.fullmatch(r"fgrasp \S+\n", capsys.readouterr().out)


def test_every_option_has_help():
    _, commands = _subparsers()
    for name, sp in commands.items():
        for action in sp._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"fgrasp {name} {'/'.join(action.option_strings) or action.dest}"


def test_serve_limits_say_their_default():
    _, commands = _subparsers()
    text = commands["serve"].format_help().split("options:", 1)[1]
    for flag in ("--max-request-bytes", "--max-points", "--max-faces", "--max-samples",
                 "--max-top-k", "--max-trace-samples"):
        help_text = text.split(flag, 1)[1].split("\n  --", 1)[0]
        assert "default" in help_text, flag
        assert "too_large" in " ".join(help_text.split()), flag


# a tracker named in prose: the word issue(s) then a number, with a space or a '#',
# or the word issue after 'the'; not file names such as the fuzz corpus's issue17_*.bin
_TRACKER = re.compile(r"\bissues?\s+#?\d+|\bissue\s*#\d+|\bthe issue'?s?\b|\bissue's\b",
                      re.IGNORECASE)


def test_no_tracker_numbers_in_help():
    parser, commands = _subparsers()
    for name, sp in commands.items():
        assert not _TRACKER.search(sp.format_help()), name
    assert not _TRACKER.search(parser.format_help())


def test_no_tracker_numbers_in_code_comments_or_docstrings():
    offenders = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for i, line in enumerate(path.read_text().splitlines(), 1):
                if _TRACKER.search(line):
                    offenders.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not offenders, "\n".join(offenders)


def test_driver_takes_config_and_the_old_spelling():
    from robot_bridge.driver import _parser

    p = _parser()
    for flag in ("--config", "--zenoh-config"):
        assert p.parse_args(["--name", "sim", flag, "z.json5"]).zenoh_config == "z.json5"
    assert "examples:" in p.format_help()


@pytest.mark.parametrize(("argv", "what"), [
    (["cloud", "from-bag", "bag", "--topic", "/p", "-o", "cloud.txt"], "a PLY point cloud"),
    (["cloud", "from-rgbd", "c.png", "d.png", "--intrinsics", "K.json", "-o", "c.obj"],
     "a PLY point cloud"),
    (["trace", "from-bag", "bag", "--wrench", "/w", "--pose", "/tf", "-o", "trace.ply"],
     "a haptic trace JSON"),
])
def test_recorded_data_outputs_must_say_their_format(argv, what, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert f"this writes {what}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
