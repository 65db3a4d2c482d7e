"""Benchmark of the command line's start-up: ``fgrasp --help`` and ``fgrasp plan --help``.

Each is run as a fresh process (``python -m fgrasp_app``), interleaved with the baseline
``python -c "import argparse"`` (the interpreter and argparse alone), so the ratio holds on
a shared, loaded machine. ``--against TREE [MODULE]`` also runs another checkout's command
line (e.g. ``--against /work/main robot_bridge.cli``, the entry point before fgrasp_app)
in the same loop, to compare a change with the tree it came from.

Run:  .venv/bin/python benchmarks/bench_startup.py [--repeats 20] [--against TREE MODULE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))


def _seconds(argv: list[str], root: str) -> float:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *argv], cwd=root, check=True, stdout=subprocess.DEVNULL,
                   env={**os.environ, "PYTHONPATH": root})
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--against", nargs=2, metavar=("TREE", "MODULE"), default=None,
                    help="another checkout and the module its command line runs as")
    a = ap.parse_args()
    cases = {"baseline: python -c 'import argparse'": (["-c", "import argparse"], ROOT),
             "fgrasp --help": (["-m", "fgrasp_app", "--help"], ROOT),
             "fgrasp plan --help": (["-m", "fgrasp_app", "plan", "--help"], ROOT)}
    if a.against:
        tree, module = a.against
        cases[f"{tree}: {module} --help"] = (["-m", module, "--help"], tree)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(a.repeats):
        for name, (argv, root) in cases.items():
            times[name].append(_seconds(argv, root))
    base = statistics.median(next(iter(times.values())))
    help_s = statistics.median(times["fgrasp --help"])
    for name, ts in times.items():
        med = statistics.median(ts)
        extra = f"  x{med / base:.2f} of the baseline" if name != next(iter(times)) else ""
        if a.against and name.startswith(a.against[0]):
            extra += f"; fgrasp --help is x{help_s / med:.3f} of it"
        print(f"{name:<48} median {1000 * med:6.0f} ms  min {1000 * min(ts):6.0f} ms{extra}")


if __name__ == "__main__":
    main()
