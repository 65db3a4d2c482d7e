"""The command-line helpers every package shares: output names and --help examples."""

import argparse

import pytest

from fgrasp_core.checks import InputError
from fgrasp_core.cli_support import check_output_suffix, with_examples


def test_output_suffix_must_say_the_format():
    check_output_suffix("est.ply", (".ply",), "-o", "a PLY point cloud")
    check_output_suffix("EST.PLY", (".ply",), "-o", "a PLY point cloud")
    check_output_suffix(None, (".ply",), "-o", "a PLY point cloud")
    with pytest.raises(InputError, match=r"-o x\.txt: this writes a PLY point cloud, but the "
                                         r"name ends in '\.txt'; give a name ending in \.ply"):
        check_output_suffix("x.txt", (".ply",), "-o", "a PLY point cloud")
    with pytest.raises(InputError, match="has no extension") as exc:
        check_output_suffix("grasps", (".npy",), "--export-out", "a numpy .npy array")
    assert exc.value.field == "export_out"
    assert exc.value.code == "format"


def test_examples_keep_their_lines_and_prose_wraps():
    p = argparse.ArgumentParser(prog="fgrasp x", description="word " * 40,
                                **with_examples("fgrasp x a.ply --long-option value   # note",
                                                "fgrasp x b.ply", note="A note."))
    text = p.format_help()
    assert "\n  fgrasp x a.ply --long-option value   # note\n  fgrasp x b.ply\n" in text
    assert text.rstrip().endswith("A note.")
    # the description is wrapped to the terminal, not one 200-character line
    assert max(len(line) for line in text.split("examples:")[0].splitlines()) <= 100
