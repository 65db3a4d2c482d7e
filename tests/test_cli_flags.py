"""An error raised by the library names the flag the user typed, not the library's name."""

from __future__ import annotations

import pytest

from fgrasp_app.cli import LIBRARY_FIELD_FLAGS, build_parser, flag_for_field, main


@pytest.fixture(scope="module")
def mug(tmp_path_factory):
    path = tmp_path_factory.mktemp("mug") / "mug.ply"
    assert main(["example", "mug", "-o", str(path)]) == 0
    return str(path)


@pytest.mark.parametrize(("argv", "flag", "library_name"), [
    (["--samples", "0"], "--samples", "n_samples"),
    (["--top", "0"], "--top", "top_k"),
])
def test_plan_errors_name_the_flag(mug, capsys, argv, flag, library_name):
    assert main(["plan", mug, "--friction", "uniform:0.5", *argv]) == 2
    err = capsys.readouterr().err
    assert f"{flag} must be an integer" in err
    assert library_name not in err


def test_flag_for_field_only_for_flags_the_command_has():
    parser = build_parser()
    assert flag_for_field(parser, "plan", "n_samples") == "--samples"
    assert flag_for_field(parser, "plan", "n_materials") is None  # plan has no --materials
    assert flag_for_field(parser, "grasp", "n_materials") == "--materials"
    assert flag_for_field(parser, "plan", "grip_force") is None  # same name: no translation
    assert flag_for_field(parser, "no-such-command", "n_samples") is None


def test_every_mapped_flag_exists_on_some_command():
    parser = build_parser()
    commands = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"][0]
    options = {o for p in commands.choices.values() for a in p._actions
               for o in a.option_strings}
    assert set(LIBRARY_FIELD_FLAGS.values()) - options == set()
