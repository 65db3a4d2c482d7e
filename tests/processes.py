"""Process helpers for the tests of worker processes: whether a pid still runs, waiting
for pids to end, killing a process group, and a job that never ends."""

import os
import signal
import time


def spin_forever():
    """A worker job that never returns (a job past every deadline)."""
    while True:
        pass


def alive(pid: int) -> bool:
    """True while ``pid`` runs (a zombie waiting for its reaper counts as dead)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def wait_dead(pids, timeout=10.0) -> list[int]:
    """Wait up to ``timeout`` s for every pid to end; return those still running."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        running = [p for p in pids if alive(p)]
        if not running:
            return []
        time.sleep(0.1)
    return [p for p in pids if alive(p)]


def kill_group(pid: int) -> None:
    """SIGKILL the process group led by ``pid``; nothing when it is gone already."""
    try:
        os.killpg(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
