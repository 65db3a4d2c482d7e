"""README.md's own commands and snippets, run in order in a temporary folder, as a new
user would run them. The blocks are read from README.md, so the two cannot drift.

How README.md marks its code blocks: an HTML comment on the line before the fence
(GitHub does not show it)::

    <!-- readme-test: run -->          run it
    <!-- readme-test: slow -->         run it only in the long test (minutes)
    <!-- readme-test: skip (why) -->   never run it, and say why

Every ``sh`` and ``python`` block must carry one, so a new block cannot go
untested by accident.

How the blocks run: in one temporary folder, in README order, with ``.venv``
linked to this checkout's and ``PYTHONPATH`` set to this checkout. Each line of
an ``sh`` block (a trailing ``\\`` joins lines) runs with bash and must exit 0;
a line ending in ``&`` starts in the background, the test waits until it
prints a line containing ``ready`` (``fgrasp serve`` and the robot driver do),
and stops it when the test ends. A ``python`` block runs as one script.

Endpoints: the README's service commands use the default endpoint, which
``FGRASP_ENDPOINT`` moves (see :mod:`grasp_service.zenoh_session`), so the test
sets it to a free port; endpoints the README writes out (``tcp/127.0.0.1:7447``
for the service, ``tcp/127.0.0.1:7448`` for the driver) are rewritten to the
same free ports before a block runs.

Test-sized runs: the experiments the README runs in minutes run here with fewer
seeds, runs, grasps or strokes (:data:`TEST_SIZED`, the same command with size options
added; README.md's Development section says so). Everything else runs as written.
"""

from __future__ import annotations

import os
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
_MARK = re.compile(r"^<!--\s*readme-test:\s*(run|slow|skip)\b(.*?)-->\s*$")
_FENCE = re.compile(r"^```(\w*)\s*$")


#: README commands run test-sized: (what the README says, what the test runs). Each is the
#: README's command with options added that only make it smaller (:data:`SIZE_OPTIONS`):
#: the paper study with one estimation run per object instead of --quick's two and two
#: grasps per mode instead of five, the active study with one seed per object and method
#: instead of two and two strokes instead of three.
TEST_SIZED = (
    ("fgrasp experiment paper --quick -o out",
     "fgrasp experiment paper --quick --runs 1 --top 2 -o out"),
    ("fgrasp experiment active --quick -o out-active",
     "fgrasp experiment active --quick --seeds 1 --budget 2 -o out-active"),
)
#: The options a test-sized run may add: how much it runs, never what.
SIZE_OPTIONS = ("--runs", "--seeds", "--top", "--budget")


def readme_blocks(text: str) -> list[dict]:
    """Return the fenced code blocks of ``text``: ``lang``, ``code``, ``mark`` (run / slow /
    skip, or None when unmarked), ``why`` and ``line`` (1-based, of the fence)."""
    lines = text.splitlines()
    blocks, i = [], 0
    while i < len(lines):
        m = _FENCE.match(lines[i])
        if not m or not m.group(1):
            i += 1
            continue
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        prev = next((lines[k] for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        mark = _MARK.match(prev.strip())
        blocks.append({"lang": m.group(1), "code": "\n".join(lines[i + 1:j]), "line": i + 1,
                       "mark": mark.group(1) if mark else None,
                       "why": mark.group(2).strip() if mark else ""})
        i = j + 1
    return blocks


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _commands(code: str) -> list[str]:
    """The shell lines of a block, continuations joined, blank lines dropped."""
    out, cur = [], ""
    for line in code.splitlines():
        cur += line[:-1] + " " if line.rstrip().endswith("\\") else line
        if not line.rstrip().endswith("\\"):
            if cur.strip():
                out.append(cur.strip())
            cur = ""
    return out


class ReadmeRunner:
    """Runs README blocks in one folder, keeping background processes until :meth:`close`."""

    def __init__(self, folder: Path, *, timeout: float):
        self.folder = folder
        self.timeout = timeout
        self.service_port, self.driver_port = _free_port(), _free_port()
        (folder / ".venv").symlink_to(ROOT / ".venv")
        self.env = {**os.environ, "PYTHONPATH": str(ROOT),
                    "FGRASP_ENDPOINT": f"tcp/127.0.0.1:{self.service_port}"}
        self.background: list[subprocess.Popen] = []
        self.log: list[str] = []

    def rewrite(self, code: str) -> str:
        for readme, test_sized in TEST_SIZED:
            code = code.replace(readme, test_sized)
        return (code.replace("127.0.0.1:7447", f"127.0.0.1:{self.service_port}")
                .replace("127.0.0.1:7448", f"127.0.0.1:{self.driver_port}"))

    def run(self, block: dict) -> None:
        code = self.rewrite(block["code"])
        where = f"README.md line {block['line']}"
        if block["lang"] == "python":
            script = self.folder / f"readme_{block['line']}.py"
            script.write_text(code + "\n")
            self._run([sys.executable, str(script)], f"{where} (python block)")
            return
        assert block["lang"] in ("sh", "bash"), f"{where}: cannot run a {block['lang']} block"
        for cmd in _commands(code):
            if re.search(r"&\s*(#.*)?$", cmd):
                self._start(re.sub(r"&\s*(#.*)?$", "", cmd), where)
            else:
                self._run(["bash", "-o", "pipefail", "-c", cmd], f"{where}: {cmd}")

    def _run(self, argv: list[str], what: str) -> None:
        t0 = time.monotonic()
        proc = subprocess.run(argv, cwd=self.folder, env=self.env, capture_output=True,
                              text=True, timeout=self.timeout)
        self.log.append(f"{time.monotonic() - t0:6.1f} s  {what}")
        assert proc.returncode == 0, (f"{what} exited {proc.returncode}\n--- stdout\n"
                                      f"{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}")

    def _start(self, cmd: str, where: str) -> None:
        proc = subprocess.Popen(["bash", "-c", f"exec {cmd}"], cwd=self.folder, env=self.env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        self.background.append(proc)
        lines: queue.Queue = queue.Queue()
        seen: list[str] = []

        def drain():
            for line in proc.stdout:
                seen.append(line)
                lines.put(line)
            lines.put(None)

        threading.Thread(target=drain, daemon=True).start()
        deadline = time.monotonic() + 120
        while True:
            try:
                line = lines.get(timeout=max(deadline - time.monotonic(), 0.1))
            except queue.Empty:
                line = None
            if line is not None and "ready" in line:
                self.log.append(f"   bg   {where}: {cmd}")
                return
            if line is None or time.monotonic() > deadline:
                raise AssertionError(f"{where}: {cmd!r} did not get ready:\n{''.join(seen)}")

    def close(self) -> None:
        for proc in self.background:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in self.background:
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)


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
    same folder (the experiments take minutes)."""
    readme_folder.timeout = 1800
    for block in readme_blocks(README.read_text()):
        if block["mark"] == "slow":
            readme_folder.run(block)
    folder = readme_folder.folder
    assert (folder / "out" / "report.html").is_file()
    assert (folder / "out-active" / "report.html").is_file()
    assert (folder / "est-remote.ply").is_file()
    print("\n".join(readme_folder.log))
