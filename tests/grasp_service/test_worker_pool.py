"""The service's worker pool: a job past its deadline loses its worker, a dead worker fails
only its own job, and workers die with their parent, even on kill -9."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from grasp_service.worker_pool import JobTimeout, WorkerDied, WorkerPool
from tests.processes import alive, kill_group, spin_forever, wait_dead

pytestmark = pytest.mark.slow


def nap(seconds):
    time.sleep(seconds)
    return os.getpid()


def die():
    os._exit(3)


def boom():
    raise ValueError("bad value")


@pytest.fixture(scope="module")
def pool():
    p = WorkerPool(2).start(timeout=60)
    yield p
    p.shutdown()


def test_a_job_past_its_deadline_has_its_worker_killed_and_replaced(pool):
    before = set(pool.pids())
    t0 = time.monotonic()
    stuck = pool.submit(spin_forever, deadline=0.5)
    other = pool.submit(nap, 0.2, deadline=10)
    assert other.result(timeout=10) in before   # the other worker was not disturbed
    with pytest.raises(JobTimeout, match="ran past its deadline"):
        stuck.result(timeout=10)
    assert time.monotonic() - t0 < 3
    t_end = time.monotonic() + 30
    while pool.ready_workers() < 2 and time.monotonic() < t_end:
        time.sleep(0.1)
    after = set(pool.pids())
    assert len(after) == 2
    assert len(before - after) == 1
    assert wait_dead(before - after) == []
    assert pool.submit(nap, 0.0, deadline=10).result(timeout=10) in after


def test_a_queued_job_past_its_deadline_times_out_without_running(pool):
    busy = [pool.submit(nap, 1.0, deadline=10) for _ in range(2)]
    late = pool.submit(nap, 0.0, deadline=0.3)
    with pytest.raises(JobTimeout, match="waited past its deadline"):
        late.result(timeout=5)
    assert all(f.result(timeout=10) for f in busy)


def test_a_dying_worker_fails_only_its_own_job(pool):
    ok = pool.submit(nap, 0.3, deadline=10)
    dead = pool.submit(die, deadline=10)
    with pytest.raises(WorkerDied, match="exit code 3"):
        dead.result(timeout=10)
    assert ok.result(timeout=10)
    with pytest.raises(RuntimeError, match="ValueError: bad value"):
        pool.submit(boom, deadline=10).result(timeout=10)
    assert pool.submit(nap, 0.0, deadline=30).result(timeout=30)


_PARENT = textwrap.dedent("""
    import sys, time
    from grasp_service.worker_pool import WorkerPool
    from tests.processes import spin_forever
    if __name__ == "__main__":
        pool = WorkerPool(2).start(timeout=60)
        busy = pool.submit(spin_forever, deadline=600)
        time.sleep(0.5)
        print(*pool.pids(), flush=True)
        time.sleep(600)
""")


def test_workers_die_with_their_parent_on_kill_9(tmp_path):
    script = tmp_path / "parent.py"
    script.write_text(_PARENT)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            env=env, start_new_session=True)
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) == 2
        assert all(alive(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        assert wait_dead(pids, timeout=5) == []
    finally:
        kill_group(proc.pid)


def _warm(pool) -> None:
    """Wait for both workers, and have each import this module (unpickling ``nap`` does),
    so a job handed to either is acknowledged at once."""
    t_end = time.monotonic() + 30
    while pool.ready_workers() < 2 and time.monotonic() < t_end:
        time.sleep(0.1)
    pids = {f.result(timeout=30) for f in [pool.submit(nap, 0.3, deadline=30) for _ in range(2)]}
    assert len(pids) == 2


def test_a_job_handed_to_a_worker_that_dies_before_starting_it_runs_on_the_next(pool):
    """A stopped worker takes the job into its pipe but never acknowledges it; when it
    is killed the job has not started, so the replacement worker runs it."""
    _warm(pool)
    busy = pool.submit(nap, 1.5, deadline=30)  # keeps the other worker away from the job
    time.sleep(0.3)
    pids = pool.pids()
    running = busy.running()
    assert running
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    job = pool.submit(nap, 0.0, deadline=60)
    time.sleep(0.5)  # handed over to the stopped idle worker (its pipe takes it)
    for pid in pids:
        os.kill(pid, signal.SIGKILL)
    with pytest.raises(WorkerDied):  # this one had started: it fails, it is not re-run
        busy.result(timeout=30)
    assert job.result(timeout=60) not in pids  # ran, on a fresh worker
    assert set(pool.pids()).isdisjoint(pids)


def test_a_handed_back_job_that_waits_past_its_deadline_times_out():
    """A job handed back to the queue (its worker died before starting it) is running as
    far as its Future knows; when it waits past its deadline for a new worker (these take
    2 s to start) it gets JobTimeout, and the pool goes on serving."""
    slow = WorkerPool(2, initializer=time.sleep, initargs=(2.0,)).start(timeout=60)
    try:
        _warm(slow)
        busy = slow.submit(nap, 3.0, deadline=30)
        time.sleep(0.3)
        stopped = slow.pids()
        for pid in stopped:
            os.kill(pid, signal.SIGSTOP)
        late = slow.submit(nap, 0.0, deadline=1.5)
        time.sleep(0.3)  # handed to the stopped idle worker
        for pid in stopped:
            os.kill(pid, signal.SIGKILL)
        with pytest.raises(WorkerDied):
            busy.result(timeout=30)
        with pytest.raises(JobTimeout, match="waited past its deadline"):
            late.result(timeout=30)
        assert slow.submit(nap, 0.0, deadline=60).result(timeout=60) not in stopped
    finally:
        slow.shutdown()
