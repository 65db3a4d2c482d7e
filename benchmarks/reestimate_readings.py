"""Re-estimate kept generalisation runs offline with three reading models, same strokes.

Usage::

    .venv/bin/python benchmarks/reestimate_readings.py OUT.json RUN_DIR [RUN_DIR ...]

For every run folder (``fgrasp experiment generalise -o RUN_DIR``) the objects' kept
clouds and strokes are re-estimated as the active loop does
(:func:`benchmarks.diagnose_generalise.estimate_case`, cached in
``RUN_DIR/diagnose-cache``) with the default reading (contacts located along the
fingertip's ridge, the press split), with the cloud-normal split on
(``split_on_normal=True``) and with the old reading (no location), and the
:func:`benchmarks.diagnose_generalise.summary` of each is printed and written. The
strokes are the run's own: the second stroke of a live run would follow its first
estimate. With the cloud-normal split on this reproduces a run made with it.
Nothing is to be chosen on held-out seeds with it; it reports.
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

VARIANTS = ("default (cloud-normal split off)", "cloud-normal split on (5 deg)",
            "old reading (no locate)")


def _patched(name: str):
    """Return the (association, estimator, spatial) ``associate`` and ``locate_contacts``
    to use for ``name``."""
    import friction_model.association as AS

    loc, assoc = AS.locate_contacts, AS.associate
    if name == VARIANTS[1]:
        loc = functools.partial(AS.locate_contacts, split_on_normal=True)
    elif name == VARIANTS[2]:
        assoc = functools.partial(AS.associate, locate=False)
    return loc, assoc


def main() -> int:
    import friction_model.association as AS
    import friction_model.estimator as E
    import friction_model.spatial as S
    from benchmarks import diagnose_generalise as dg

    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out_path, runs = sys.argv[1], sys.argv[2:]
    rows: dict = {v: [] for v in VARIANTS}
    saved = AS.locate_contacts, AS.associate
    for run in runs:
        cases = dg.load_cases(dg.build_cache(run, str(Path(run) / "diagnose-cache")))
        for name in VARIANTS:
            loc, assoc = _patched(name)
            AS.locate_contacts, E.associate, S.associate = loc, assoc, assoc
            try:
                for c in cases:
                    k = min(2, len(c["traces"]))
                    est, _ = dg.estimate_case(c, k)
                    rows[name].append(dg.diagnose(c, k, est))
            finally:
                AS.locate_contacts = saved[0]
                E.associate = S.associate = saved[1]
    out = {}
    for name, r in rows.items():
        s = dg.summary(r)
        out[name] = s
        print(f"{name}: n {s['n']} median {s['median']:.3f} p90 {s['p90']:.3f} within 2 SD "
              f"{s['within_2sd_mean']:.3f} pooled {s['within_2sd_pooled']:.3f}")
    Path(out_path).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
