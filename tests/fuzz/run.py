"""``make fuzz``: every reader over >= 2,000 mutated inputs; prints the counts.

    python -m tests.fuzz.run [--per-reader 2000] [--seed 17] [--targets ply trace ...]
                             [--save-crashes]

Prints one row per reader (inputs, valid, InputError, crashes, hangs, slowest
input) and exits 1 when any reader crashed or hung; ``--save-crashes`` writes
each failing input into ``tests/fuzz_corpus/<reader>/`` for the regression test.
"""

from __future__ import annotations

import argparse
import sys
import time

from tests.fuzz.runner import HEADER, fuzz, fuzz_pool, save_crash
from tests.fuzz.service_fuzz import fuzz_service
from tests.fuzz.targets import REQUEST_TARGET, TARGETS


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz.run")
    parser.add_argument("--per-reader", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=17)
    parser.add_argument("--targets", nargs="+", default=[*TARGETS, REQUEST_TARGET],
                        choices=[*TARGETS, REQUEST_TARGET])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--save-crashes", action="store_true")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    results = []
    print(HEADER, flush=True)
    files = [t for t in args.targets if t != REQUEST_TARGET]
    if files:
        with fuzz_pool(args.workers) as (pool, base):
            for name in files:
                c = fuzz(name, args.per_reader, args.seed, pool, base)
                results.append(c)
                print(c.row(), flush=True)
    if REQUEST_TARGET in args.targets:
        c = fuzz_service(args.per_reader, args.seed, workers=args.workers)
        results.append(c)
        print(c.row(), flush=True)
    bad = 0
    for c in results:
        for outcome, detail, data in c.failures:
            bad += 1
            where = save_crash(c.target, data) if args.save_crashes else ""
            print(f"{c.target}: {outcome}: {detail} {where}", file=sys.stderr)
    total = sum(c.inputs for c in results)
    print(f"{total} inputs in {time.perf_counter() - t0:.0f} s; {bad} crashes or hangs")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
