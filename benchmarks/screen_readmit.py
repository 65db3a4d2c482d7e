"""Screen the re-admission of a starved colour class's set-aside samples offline, same strokes.

Usage::

    .venv/bin/python benchmarks/screen_readmit.py OUT.json RUN_DIR [RUN_DIR ...]

For every run folder of ``fgrasp experiment generalise`` on the tuning seeds
(:data:`friction_model.params.TUNING_SEEDS`; any other seed is refused) the final
estimate is rebuilt from the run's own strokes as the active loop builds it
(:func:`benchmarks.diagnose_generalise.estimate_case` on every stroke, cached in
``RUN_DIR/diagnose-cache``), once without re-admission and once per variant of
``ASSOCIATION.readmit_edge_radius``, ``ASSOCIATION.readmit_footprint`` and
``SPATIAL.readmit_reading_sd``, with the re-admitted samples in the colour mixture's
fit too or in the spatial model only. Printed and written: the
:func:`benchmarks.diagnose_generalise.summary` of each, the mean unexplored MAE, the
objects better / worse by more than 0.005 than without, and the re-admitted
samples. The strokes are fixed: a live run's second stroke would follow its first
estimate, so this is a screen, not the result.
"""

from __future__ import annotations

import functools
import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

#: (name, readmit_edge_radius m, readmit_footprint, readmit_reading_sd, also in the
#: mixture's fit); the first is re-admission off.
VARIANTS = (("off", None, None, None, None),
            ("r4 fp", 0.004, True, 0.15, True),
            ("r4 fp spatial only", 0.004, True, 0.15, False),
            ("r0 fp spatial only", 0.0, True, 0.15, False),
            ("r3 fp spatial only", 0.003, True, 0.15, False),
            ("r5 fp spatial only", 0.005, True, 0.15, False),
            ("r4 spatial only", 0.004, False, 0.15, False),
            ("r4 fp spatial only sd0", 0.004, True, 0.0, False),
            ("r4 fp spatial only sd0.3", 0.004, True, 0.3, False))
PAIRED = 0.005  # MAE change that counts an object better / worse


def main() -> int:
    import friction_model.association as AS
    import friction_model.estimator as E
    import friction_model.spatial as S
    from benchmarks import diagnose_generalise as dg
    from friction_model.params import TUNING_SEEDS

    if len(sys.argv) < 3:
        print(__doc__, file=sys.stderr)
        return 2
    out_path, runs = sys.argv[1], sys.argv[2:]
    cases = []
    for run in runs:
        cases += dg.load_cases(dg.build_cache(run, str(Path(run) / "diagnose-cache")))
    bad = [c["seed"] for c in cases if c["seed"] not in TUNING_SEEDS]
    if bad:
        print(f"refused: seeds {bad} are not tuning seeds ({TUNING_SEEDS})", file=sys.stderr)
        return 2
    saved = AS.associate
    out: dict = {"description": __doc__.split("\n")[0], "variants": {}}
    base = None
    for name, radius, footprint, sd, in_mixture in VARIANTS:
        on = radius is not None
        if on:
            E.associate = S.associate = functools.partial(
                saved, readmit_edge_radius=radius, readmit_footprint=footprint)
        rows, n_back = [], 0
        try:
            for c in cases:
                k = len(c["traces"])
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    kw = {"readmit_starved": on}
                    if on:
                        kw["readmit_reading_sd"] = sd
                    mix = {"readmit_starved": bool(on and in_mixture)}
                    est, trace = dg.estimate_case(c, k, estimator=mix,
                                                  **kw)
                    if on:
                        n_back += _readmitted(c, trace, radius, footprint)
                row = dg.diagnose(c, k, est)
                row["seed"] = c["seed"]
                rows.append(row)
        finally:
            E.associate = S.associate = saved
        s = dg.summary(rows)
        mae = np.array([r["mae_unexplored"] for r in rows])
        s["mean"] = float(mae.mean())
        s["readmitted_samples"] = n_back
        unt = [m for r in rows for m in r["materials"] if m["kind"] == "untouched"]
        s["untouched_sd_median"] = float(np.median([m["sd_median"] for m in unt])) \
            if unt else None
        if base is None:
            base = mae
        s["better"] = int((mae < base - PAIRED).sum())
        s["worse"] = int((mae > base + PAIRED).sum())
        s["changed"] = {int(r["seed"]): [round(float(b), 4), round(float(m), 4)]
                        for r, b, m in zip(rows, base, mae, strict=True)
                        if abs(m - b) > PAIRED}
        s["rows"] = [{"seed": r["seed"], "mae_unexplored": r["mae_unexplored"],
                      "within_2sd": r["within_2sd"], "materials": r["materials"]}
                     for r in rows]
        out["variants"][name] = s
        print(f"{name}: n {s['n']} median {s['median']:.4f} mean {s['mean']:.4f} p90 "
              f"{s['p90']:.3f} within 2 SD {s['within_2sd_mean']:.3f} better {s['better']} "
              f"worse {s['worse']} readmitted {n_back} changed {s['changed']}", flush=True)
    Path(out_path).write_text(json.dumps(out, indent=1) + "\n")
    return 0


def _readmitted(case: dict, trace, radius: float, footprint: bool) -> int:
    """Samples of ``trace`` re-admitted on ``case``'s cloud by the spatial update's call."""
    from friction_model.association import associate
    from friction_model.color_classes import color_classes
    from friction_model.params import ASSOCIATION as A
    from friction_model.params import SPATIAL

    obj, labels = case["obj"], case["labels"]
    _, ridx = np.unique(labels, return_inverse=True)
    a = associate(trace, obj.xyz, obj.rgb, edge_radius=A.edge_radius,
                  force_ratio=A.force_ratio, max_mu=A.max_mu,
                  point_class=color_classes(obj.rgb, labels)[ridx.ravel()],
                  readmit_below=SPATIAL.min_class_samples, readmit_edge_radius=radius,
                  readmit_footprint=footprint)
    return a.n_readmitted


if __name__ == "__main__":
    raise SystemExit(main())
