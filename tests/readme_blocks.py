"""Reading and running README.md's code blocks, for ``tests/test_readme*.py``: README.md's
own commands and snippets, run in order in a temporary folder, as a new user would run
them. The blocks are read from README.md, so the two cannot drift.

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

A plain ``.venv/bin/fgrasp ...`` line (words only, at most a trailing ``> FILE``) runs
in a process forked from :mod:`tests.readme_forkserver`, which has
imported numpy, scipy, trimesh and the fgrasp packages once: a process of its own per
command (folder, environment, output, exit status), without a fresh interpreter's
imports each time. The first ``fgrasp`` line of a run, every background line and every
other shell line still run through bash and the console script.

Endpoints: the README's service commands use the default endpoint, which
``FGRASP_ENDPOINT`` moves (see :mod:`fgrasp_core.zenoh`), so the test
sets it to a free port; endpoints the README writes out (``tcp/127.0.0.1:7447``
for the service, ``tcp/127.0.0.1:7448`` for the driver) are rewritten to the
same free ports before a block runs.

Test-sized runs: the experiments the README runs in minutes run here with fewer
seeds, runs, grasps or strokes (:data:`TEST_SIZED`, the same command with size options
added; README.md's Development section says so). Everything else runs as written.

Where the blocks run: a ``slow`` block holding one of those experiments reads nothing an
earlier block wrote and starts nothing a later one uses, so it runs on its own, in a folder
of its own (:func:`standalone_blocks`; ``tests/test_readme_paper.py`` and
``tests/test_readme_active.py``), and ``make test``'s two workers run it beside the rest of
the README (``tests/test_readme.py``: every ``run`` block, then the other ``slow`` ones, in
README order, in one folder). Were a later block to use what a standalone block wrote, it
would fail for the missing file, not pass by accident.
"""

from __future__ import annotations

import json
import os
import queue
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from tests.loopback import free_port

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
_MARK = re.compile(r"^<!--\s*readme-test:\s*(run|slow|skip)\b(.*?)-->\s*$")
_FENCE = re.compile(r"^```(\w*)\s*$")
#: A word of a command line the fork server may run: no shell syntax in it.
_PLAIN_WORD = re.compile(r"[\w./:,=+@%-]+")


#: README commands run test-sized: (what the README says, what the test runs). Each is the
#: README's command with options added that only make it smaller (:data:`SIZE_OPTIONS`):
#: the paper study with one estimation run per object instead of --quick's two and one
#: grasp per mode instead of five, the active study with one seed per object and method
#: instead of two and two strokes instead of three.
TEST_SIZED = (
    ("fgrasp experiment paper --quick -o out",
     "fgrasp experiment paper --quick --runs 1 --top 1 -o out"),
    ("fgrasp experiment active --quick -o out-active",
     "fgrasp experiment active --quick --seeds 1 --budget 2 -o out-active"),
)
#: The options a test-sized run may add: how much it runs, never what.
SIZE_OPTIONS = ("--runs", "--seeds", "--top", "--budget")
#: The standalone blocks' test files, by the experiment command (:data:`TEST_SIZED`) each
#: runs; every test-sized command has one, so none goes untested.
STANDALONE_FILES = {
    "fgrasp experiment paper --quick -o out": "tests/test_readme_paper.py",
    "fgrasp experiment active --quick -o out-active": "tests/test_readme_active.py",
}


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


def standalone_command(block: dict) -> str | None:
    """The test-sized experiment command (README spelling) a ``slow`` block runs, which makes
    it a block that runs on its own, in a folder of its own; None for every other block."""
    if block["mark"] != "slow":
        return None
    found = [readme for readme, _ in TEST_SIZED if readme in block["code"]]
    assert len(found) <= 1, f"README.md line {block['line']}: two experiments in one block"
    return found[0] if found else None


def standalone_blocks(text: str, command: str) -> list[dict]:
    """The ``slow`` blocks of ``text`` that run ``command`` (one of :data:`TEST_SIZED`'s
    README spellings): each runs on its own, in a folder of its own."""
    return [b for b in readme_blocks(text) if standalone_command(b) == command]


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
        self.service_port, self.driver_port = free_port(), free_port()
        (folder / ".venv").symlink_to(ROOT / ".venv")
        self.env = {**os.environ, "PYTHONPATH": str(ROOT),
                    "FGRASP_ENDPOINT": f"tcp/127.0.0.1:{self.service_port}"}
        self.background: list[subprocess.Popen] = []
        self.log: list[str] = []
        self.forks: ForkServer | None = None
        self.console_script_run = False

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
                continue
            plain = plain_fgrasp(cmd)
            if plain is not None and self.console_script_run:
                self._forked(*plain, f"{where}: {cmd}")
            else:
                self.console_script_run |= plain is not None
                self._run(["bash", "-o", "pipefail", "-c", cmd], f"{where}: {cmd}")

    def _run(self, argv: list[str], what: str) -> None:
        t0 = time.monotonic()
        proc = subprocess.run(argv, cwd=self.folder, env=self.env, capture_output=True,
                              text=True, timeout=self.timeout)
        self.log.append(f"{time.monotonic() - t0:6.1f} s  {what}")
        assert proc.returncode == 0, (f"{what} exited {proc.returncode}\n--- stdout\n"
                                      f"{proc.stdout[-3000:]}\n--- stderr\n{proc.stderr[-3000:]}")

    def _forked(self, argv: list[str], redirect: str | None, what: str) -> None:
        """Run ``argv`` (``fgrasp ...``) in a process forked from the fork server, stdout
        to ``redirect`` (a file in the folder) when given; as :meth:`_run`, it must exit 0
        within the timeout."""
        if self.forks is None:
            self.forks = ForkServer(self.folder, self.env)
        t0 = time.monotonic()
        status, out, err = self.forks.run(argv, None if redirect is None else
                                          self.folder / redirect, timeout=self.timeout)
        self.log.append(f"{time.monotonic() - t0:6.1f} s  {what}")
        assert status == 0, (f"{what} exited {status}\n--- stdout\n"
                             f"{out[-3000:]}\n--- stderr\n{err[-3000:]}")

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
        if self.forks is not None:
            self.forks.close()
        for proc in self.background:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in self.background:
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)


def plain_fgrasp(cmd: str) -> tuple[list[str], str | None] | None:
    """``(["fgrasp", *args], redirect)`` for a line that runs ``.venv/bin/fgrasp`` with plain
    words only (a trailing ``# comment`` and ``> FILE`` allowed); None for any other line,
    which runs through bash."""
    try:
        words = shlex.split(cmd, comments=True)
    except ValueError:
        return None
    redirect = None
    if len(words) >= 3 and words[-2] == ">":
        words, redirect = words[:-2], words[-1]
    if not words or words[0] != ".venv/bin/fgrasp":
        return None
    if not all(_PLAIN_WORD.fullmatch(w) for w in words[1:] + [redirect or "x"]):
        return None
    return ["fgrasp", *words[1:]], redirect


class ForkServer:
    """The :mod:`tests.readme_forkserver` process of one ReadmeRunner: started with the
    runner's folder and environment, stopped by :meth:`close`."""

    def __init__(self, folder: Path, env: dict):
        self.io = Path(tempfile.mkdtemp(prefix="readme-io-"))
        self.proc = subprocess.Popen([sys.executable, "-m", "tests.readme_forkserver"],
                                     cwd=folder, env=env, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1)
        self.replies: queue.Queue = queue.Queue()
        threading.Thread(target=self._drain, daemon=True).start()
        self.n = 0

    def _drain(self) -> None:
        for line in self.proc.stdout:
            self.replies.put(json.loads(line))
        self.replies.put(None)

    def _reply(self, timeout: float | None) -> dict:
        try:
            reply = self.replies.get(timeout=timeout)
        except queue.Empty:
            reply = {}
        if reply is None:
            raise RuntimeError(f"the README fork server ended (exit {self.proc.wait()})")
        return reply

    def run(self, argv: list[str], stdout: Path | None, *, timeout: float
            ) -> tuple[int, str, str]:
        """Run ``argv`` in a forked child; return (exit status, stdout, stderr). Raises
        subprocess.TimeoutExpired (the child killed) past ``timeout`` s."""
        self.n += 1
        out = stdout or self.io / f"{self.n}.out"
        err = self.io / f"{self.n}.err"
        self.proc.stdin.write(json.dumps({"argv": argv, "stdout": str(out),
                                          "stderr": str(err)}) + "\n")
        self.proc.stdin.flush()
        started = self._reply(120)
        if "pid" not in started:
            raise RuntimeError("the README fork server did not fork within 120 s")
        pid = started["pid"]
        reply = self._reply(timeout)
        if "status" not in reply:
            os.kill(pid, signal.SIGKILL)
            self._reply(30)
            raise subprocess.TimeoutExpired(argv, timeout)
        text = [p.read_text(errors="replace") if p.exists() else "" for p in (out, err)]
        return reply["status"], text[0], text[1]

    def close(self) -> None:
        self.proc.stdin.close()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(10)
        for p in self.io.iterdir():
            p.unlink()
        self.io.rmdir()


def run_standalone(folder: Path, command: str) -> ReadmeRunner:
    """Run the one ``slow`` block of README.md that runs ``command`` (a README spelling in
    :data:`TEST_SIZED`) in ``folder``, test-sized, as :class:`ReadmeRunner` runs any block;
    returns the runner (its ``log``: seconds per command)."""
    blocks = standalone_blocks(README.read_text(), command)
    assert len(blocks) == 1, f"README.md: {command!r} is in {len(blocks)} slow blocks, not 1"
    runner = ReadmeRunner(folder, timeout=1800)
    try:
        runner.run(blocks[0])
    finally:
        runner.close()
    return runner
