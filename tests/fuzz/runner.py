"""Run a fuzz target over mutated inputs in worker processes, within a time and memory bound.

Each input runs in a worker process of :class:`grasp_service.worker_pool.WorkerPool`
(the service's own pool, whose deadline kills a worker that runs too long), with
its address space limited (``RLIMIT_AS``) so a reader that allocates for a
declared size it was not given fails with MemoryError instead of taking the
machine. Outcomes: ``valid``, ``input_error`` (the documented refusal),
``crash`` (any other exception, or the worker died), ``hang`` (over the time
bound, finished or killed).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from tests.fuzz.mutate import mutate
from tests.fuzz.targets import TARGETS, corpus_dir, workdir_for

__all__ = ["Counts", "fuzz_pool", "fuzz", "run_input", "save_crash"]

#: An input that takes longer than this (s) is a hang.
HANG_S = 5.0
#: Address space a worker may add to what it had after its imports (bytes).
MEMORY_BOUND = 2 << 30


@dataclass
class Counts:
    """The outcome counts of one fuzz run of one target."""

    target: str
    inputs: int = 0
    valid: int = 0
    input_error: int = 0
    crashes: int = 0
    hangs: int = 0
    slowest_s: float = 0.0
    failures: list = field(default_factory=list)   # (outcome, detail, input bytes)

    def add(self, outcome: str, seconds: float, detail: str, data: bytes) -> None:
        self.inputs += 1
        self.slowest_s = max(self.slowest_s, seconds)
        if outcome in ("valid", "input_error"):
            setattr(self, outcome, getattr(self, outcome) + 1)
        else:
            if outcome == "crash":
                self.crashes += 1
            else:
                self.hangs += 1
            self.failures.append((outcome, detail, data))

    def row(self) -> str:
        return (f"{self.target:<13} {self.inputs:>7} {self.valid:>7} {self.input_error:>11} "
                f"{self.crashes:>8} {self.hangs:>6} {self.slowest_s:>9.2f}")


HEADER = (f"{'reader':<13} {'inputs':>7} {'valid':>7} {'InputError':>11} {'crashes':>8} "
          f"{'hangs':>6} {'slowest_s':>9}")


def _worker_init(memory_bound: int) -> None:
    import resource

    # import every reader once, before the address space is bounded
    import grasp_service.service  # noqa: F401
    import robot_bridge.objects.validate  # noqa: F401
    from meshing.friction_mesh import FrictionMesh  # noqa: F401
    from tests.fuzz.targets import tiny_mesh

    tiny_mesh()
    try:
        with open("/proc/self/status") as fh:
            vm = next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmSize:"))
        limit = vm + memory_bound
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (OSError, StopIteration, ValueError):
        pass  # not Linux: the time bound still holds


def run_input(target: str, data: bytes, base: str) -> tuple[str, float, str]:
    """Run one input through ``target``; return ``(outcome, seconds, detail)``."""
    t0 = time.perf_counter()
    try:
        outcome = TARGETS[target].run(data, workdir_for(base))
        detail = ""
    except MemoryError:
        outcome, detail = "crash", "MemoryError (over the memory bound)"
    except BaseException as exc:  # noqa: BLE001 - every other exception is the finding
        tb = traceback.extract_tb(exc.__traceback__)[-3:]
        where = "; ".join(f"{os.path.basename(f.filename)}:{f.lineno}" for f in tb)
        outcome, detail = "crash", f"{type(exc).__name__}: {str(exc)[:300]} at {where}"
    seconds = time.perf_counter() - t0
    if outcome in ("valid", "input_error") and seconds > HANG_S:
        outcome, detail = "hang", f"took {seconds:.1f} s"
    return outcome, seconds, detail


class fuzz_pool:  # noqa: N801 - a context manager used like a function
    """``with fuzz_pool(workers) as (pool, base):`` worker processes and a scratch folder."""

    def __init__(self, workers: int = 2, memory_bound: int = MEMORY_BOUND):
        from grasp_service.worker_pool import WorkerPool

        self.base = tempfile.mkdtemp(prefix="fgrasp-fuzz-")
        self.pool = WorkerPool(workers, initializer=_worker_init, initargs=(memory_bound,),
                               env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                                    "FGRASP_THREADS": "1"})

    def __enter__(self):
        self.pool.start(timeout=180)
        return self.pool, self.base

    def __exit__(self, *exc):
        self.pool.shutdown()
        shutil.rmtree(self.base, ignore_errors=True)


def inputs_for(target: str, n: int, seed: int):
    """Yield ``n`` inputs of ``target``: its seeds unchanged first, then mutations."""
    t = TARGETS[target]
    seeds = t.seeds()
    rng = np.random.default_rng(seed)
    for i in range(n):
        if i < len(seeds):
            yield seeds[i]
        else:
            yield mutate(seeds[int(rng.integers(len(seeds)))], rng, t.kinds)


def fuzz(target: str, n: int, seed: int, pool, base: str, *, kill_s: float = 2 * HANG_S,
         inputs=None) -> Counts:
    """Return the counts of ``n`` inputs of ``target`` (or the given ``inputs``) run in
    ``pool``, as many at once as it has workers."""
    from grasp_service.worker_pool import JobTimeout, WorkerDied

    counts = Counts(target)
    source = iter(inputs if inputs is not None else inputs_for(target, n, seed))
    inflight: list = []

    def collect(item):
        fut, data, t0 = item
        try:
            outcome, seconds, detail = fut.result()
        except JobTimeout:
            outcome, seconds, detail = "hang", time.perf_counter() - t0, "killed past the bound"
        except WorkerDied as exc:
            outcome, seconds, detail = "crash", time.perf_counter() - t0, f"worker died: {exc}"
        counts.add(outcome, seconds, detail, data)

    for data in source:
        # only as many at once as there are ready workers: a replacement worker takes
        # seconds to start, and waiting for it must not count against an input's bound
        while len(inflight) >= pool.ready_workers():
            done = [x for x in inflight if x[0].done()]
            if not done:
                time.sleep(0.002)
                continue
            for x in done:
                inflight.remove(x)
                collect(x)
        inflight.append((pool.submit(run_input, target, data, base, deadline=kill_s), data,
                         time.perf_counter()))
    for x in inflight:
        collect(x)
    return counts


def save_crash(target: str, data: bytes) -> str:
    """Write a failing input into the regression corpus; return its path."""
    d = corpus_dir() / target
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"{hashlib.sha256(data).hexdigest()[:16]}.bin"
    path.write_bytes(data)
    return str(path)
