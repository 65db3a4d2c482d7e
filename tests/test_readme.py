"""README.md's own commands and snippets, run in order in a temporary folder, as a new
user would run them (how: :mod:`tests.readme_blocks`). This file runs every ``run`` block
and then the ``slow`` ones that are not standalone; the two standalone experiments run in
``tests/test_readme_paper.py`` and ``tests/test_readme_active.py``, so that ``make test``'s
two workers share the README."""

from __future__ import annotations

import re

import pytest

from tests.readme_blocks import (
    README,
    ROOT,
    SIZE_OPTIONS,
    STANDALONE_FILES,
    TEST_SIZED,
    ForkServer,
    ReadmeRunner,
    _commands,
    plain_fgrasp,
    readme_blocks,
    standalone_blocks,
    standalone_command,
)


@pytest.fixture(scope="module")
def readme_folder(tmp_path_factory):
    """A :class:`ReadmeRunner` that has run every block marked ``run``, in README order,
    in one folder; its background processes live until the module's tests end. The long
    test continues in the same folder with the ``slow`` blocks, so the ``run`` blocks run
    once for both tests."""
    runner = ReadmeRunner(tmp_path_factory.mktemp("readme"), timeout=300)
    try:
        for block in readme_blocks(README.read_text()):
            if block["mark"] == "run":
                runner.run(block)
        yield runner
    finally:
        runner.close()


def test_every_readme_block_says_how_it_is_tested():
    blocks = readme_blocks(README.read_text())
    code = [b for b in blocks if b["lang"] in ("sh", "bash", "python")]
    assert code, "README.md has no code blocks"
    unmarked = [b["line"] for b in code if b["mark"] is None]
    assert not unmarked, f"README.md code blocks without a readme-test mark at lines {unmarked}"
    for b in code:
        if b["mark"] == "skip":
            assert re.fullmatch(r"\(.{3,}\)", b["why"]), \
                f"README.md line {b['line']}: say why the block is skipped"
    assert sum(b["mark"] == "run" for b in code) >= 5


def test_block_parser_reads_marks_continuations_and_background():
    text = ("intro\n\n<!-- readme-test: run -->\n```sh\nfgrasp a \\\n  --b 1\nfgrasp serve &"
            "   # note\n```\n\n```python\nprint(1)\n```\n<!-- readme-test: skip (why) -->\n\n"
            "```sh\nmake test\n```\n")
    blocks = readme_blocks(text)
    assert [(b["lang"], b["mark"], b["line"]) for b in blocks] == \
        [("sh", "run", 4), ("python", None, 10), ("sh", "skip", 15)]
    assert _commands(blocks[0]["code"]) == ["fgrasp a    --b 1", "fgrasp serve &   # note"]
    assert blocks[2]["why"] == "(why)"


def test_every_test_sized_command_is_in_a_slow_block():
    # a README edit that drops or respells one must not silently run it full-sized (or not
    # at all): each appears once, in a block the long test runs
    slow = "\n".join(b["code"] for b in readme_blocks(README.read_text()) if b["mark"] == "slow")
    for readme, test_sized in TEST_SIZED:
        assert slow.count(readme) == 1, f"README.md: {readme!r} is not in a slow block"
        added = test_sized.split()[4:len(test_sized.split()) - len(readme.split()) + 4]
        assert test_sized.split() == [*readme.split()[:4], *added, *readme.split()[4:]], \
            "a test-sized run only adds options"
        assert added[::2], "a test-sized run adds at least one option"
        assert set(added[::2]) <= set(SIZE_OPTIONS), added
        assert all(v.isdigit() for v in added[1::2]), added


def test_each_test_sized_experiment_runs_standalone_in_its_own_file():
    # the standalone blocks leave the in-order run to tests/test_readme_*.py: each of them
    # holds one test-sized experiment, and each such experiment has its own test file that
    # runs exactly that block
    text = README.read_text()
    assert set(STANDALONE_FILES) == {readme for readme, _ in TEST_SIZED}
    for readme, path in STANDALONE_FILES.items():
        assert len(standalone_blocks(text, readme)) == 1, readme
        source = (ROOT / path).read_text()
        assert f"run_standalone(tmp_path, {readme!r})" in source, (path, readme)
    assert any(b["mark"] == "slow" and standalone_command(b) is None
               for b in readme_blocks(text)), "the in-order run has no slow block left"
    with pytest.raises(AssertionError, match="two experiments in one block"):
        standalone_command({"mark": "slow", "line": 1,
                            "code": "\n".join(readme for readme, _ in TEST_SIZED)})
    assert standalone_command({"mark": "run", "line": 1, "code": TEST_SIZED[0][0]}) is None


def test_only_plain_fgrasp_lines_run_in_forked_processes():
    # words and one trailing redirect: forked; anything bash would treat otherwise: bash
    assert plain_fgrasp(".venv/bin/fgrasp plan mug.ply --friction lcb:2 --json > g.json"
                        "   # note") == (["fgrasp", "plan", "mug.ply", "--friction", "lcb:2",
                                          "--json"], "g.json")
    assert plain_fgrasp(".venv/bin/fgrasp demo") == (["fgrasp", "demo"], None)
    for shell in (".venv/bin/fgrasp plan m.ply | head", ".venv/bin/fgrasp plan $HOME/m.ply",
                  ".venv/bin/fgrasp plan m.ply >> g.json", ".venv/bin/fgrasp a && ls",
                  ".venv/bin/fgrasp plan m.ply 2> err", "fgrasp demo",
                  ".venv/bin/python -m robot_bridge.driver", ".venv/bin/fgrasp plan 'a b",
                  ".venv/bin/fgrasp plan *.ply"):
        assert plain_fgrasp(shell) is None, shell


def test_forked_commands_give_their_exit_status_and_output(tmp_path):
    """A forked README command fails as the process would: its exit status (2 for a bad
    input, as the console script returns), its stderr, and a ``> FILE`` of its stdout."""
    runner = ReadmeRunner(tmp_path, timeout=120)
    try:
        runner.console_script_run = True
        with pytest.raises(AssertionError, match=r"exited 2\n(.|\n)*no-such\.ply"):
            runner.run({"lang": "sh", "line": 1,
                        "code": ".venv/bin/fgrasp plan no-such.ply --json > g.json"})
        assert (tmp_path / "g.json").read_text() == ""
        with pytest.raises(AssertionError, match=r"exited 2\n(.|\n)*invalid choice"):
            runner.run({"lang": "sh", "line": 2, "code": ".venv/bin/fgrasp no-such-command"})
        status, out, err = runner.forks.run(["fgrasp", "--version"], None, timeout=60)
        assert (status, err) == (0, "")
        assert out.startswith("fgrasp")
    finally:
        runner.close()
    assert isinstance(runner.forks, ForkServer)
    assert runner.forks.proc.returncode == 0


def test_slow_blocks_come_after_every_run_block():
    # the long test runs the ``slow`` blocks after all ``run`` blocks (readme_folder):
    # that is README order only while no ``run`` block follows a ``slow`` one
    marks = [b["mark"] for b in readme_blocks(README.read_text()) if b["mark"] in ("run", "slow")]
    assert "slow" in marks
    assert "run" not in marks[marks.index("slow"):], \
        "README.md: a readme-test: run block after a slow one; mark it slow or move it up"


@pytest.mark.slow
def test_readme_first_hour(readme_folder):
    """The blocks marked ``run``: example mesh, planning, the service and its store,
    the snippets, compare, demo (about a minute)."""
    folder = readme_folder.folder
    assert (folder / "mug.ply").is_file()
    assert (folder / "grasps.png").is_file()
    assert (folder / "grasps.npy").is_file()
    assert (folder / "demo-out" / "demo_grasps.png").is_file()
    print("\n".join(readme_folder.log))


@pytest.mark.slow
def test_readme_everything(readme_folder):
    """Every block marked ``run`` (readme_folder) and then ``slow``, in order, in the
    same folder, but for the standalone experiments (their own files)."""
    readme_folder.timeout = 1800
    for block in readme_blocks(README.read_text()):
        if block["mark"] == "slow" and standalone_command(block) is None:
            readme_folder.run(block)
    folder = readme_folder.folder
    assert (folder / "est-remote.ply").is_file()
    assert (folder / "grasps.json").is_file()
    print("\n".join(readme_folder.log))
