"""The experiment report: one self-contained HTML page and metrics.json.

Images are embedded as base64 data URIs, so the page needs no network and no
files beside it.
"""

from __future__ import annotations

import base64
import html
import json
import os

from fgrasp_core.fileio import atomic_write

__all__ = ["write_report", "write_metrics", "data_uri"]


def data_uri(png_path: str) -> str:
    """Return a ``data:image/png;base64,...`` URI of a PNG file."""
    with open(png_path, "rb") as fh:
        return "data:image/png;base64," + base64.b64encode(fh.read()).decode("ascii")


def write_metrics(metrics: dict, out_dir: str) -> str:
    """Write ``out_dir/metrics.json`` atomically; return its path."""
    path = os.path.join(out_dir, "metrics.json")
    atomic_write(path, json.dumps(metrics, indent=1, allow_nan=False))
    return path


def _fmt(v, digits: int = 3) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return html.escape(str(v))


def _table(headers: list[str], rows: list[list]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _img(path: str, alt: str) -> str:
    return f'<figure><img src="{data_uri(path)}" alt="{html.escape(alt)}"><figcaption>' \
           f'{html.escape(alt)}</figcaption></figure>'


_STYLE = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222}
h1{font-size:1.6em}h2{margin-top:2em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:.85em;margin:1em 0}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right}
th{background:#f3f3f3}td:first-child,th:first-child{text-align:left}
figure{display:inline-block;margin:.5em;vertical-align:top}
figure img{max-width:560px;border:1px solid #ddd}
figcaption{font-size:.8em;color:#555;max-width:560px}
.pass{color:#1a7f37}.fail{color:#c62828}
"""


def write_report(out_dir: str, metrics: dict, *, images: dict[str, list[tuple[str, str]]],
                 targets: list[tuple[str, bool, str]],
                 title: str = "the paper's experiments, scored against ground truth",
                 tables: dict[str, tuple[list[str], list[list]]] | None = None) -> str:
    """Write ``out_dir/report.html``; return its path.

    Parameters
    ----------
    metrics : dict
        The content of metrics.json (``objects``, ``grasp_study``, ``repeatability``...).
    images : dict of section -> list of (png path, caption)
    targets : list of (statement, met, measured)
        The experiment's targets and whether this run met them.
    title : str
        What the page reports, after "friction-grasp: ".
    tables : dict of section -> (headers, rows), optional
        More tables, each under its own heading, after the targets.
    """
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>friction-grasp: "
             f"{html.escape(title)}</title><style>{_STYLE}</style></head><body>",
             f"<h1>friction-grasp: {html.escape(title)}</h1>",
             f"<p>{html.escape(metrics.get('description', ''))}</p>"]
    if targets:
        parts.append("<h2>Targets</h2><ul>")
        for text, met, measured in targets:
            cls = "pass" if met else "fail"
            parts.append(f"<li class='{cls}'>{'met' if met else 'NOT met'}: "
                         f"{html.escape(text)} &mdash; {html.escape(measured)}</li>")
        parts.append("</ul>")
    for section, (headers, rows) in (tables or {}).items():
        parts.append(f"<h2>{html.escape(section)}</h2>")
        parts.append(_table(headers, rows))
    objs = metrics.get("objects", {})
    if objs:
        parts.append("<h2>Estimation</h2>")
        rows = [[name, f"{m['materials_true']} / {m['materials_found']}",
                 m["materials_touched"], m["mae_explored"], m["mae_unexplored"],
                 m["within_2sd"], m["sd_untouched_over_touched"], m["seconds"]]
                if not m.get("failed") else
                [name, f"run failed: {m['error']}", None, None, None, None, None, m["seconds"]]
                for name, m in objs.items()]
        parts.append(_table(["object", "materials true / found", "touched", "MAE explored",
                             "MAE unexplored", "within 2 SD", "SD untouched / touched",
                             "seconds"], rows))
        stage_rows = [[name] + [m.get("stage_seconds", {}).get(s) for s in
                                ("capture", "explore", "estimate", "mesh", "plan", "trials")]
                      for name, m in objs.items()]
        parts.append("<p>Runtime per stage (s):</p>")
        parts.append(_table(["object", "capture", "explore", "estimate", "mesh", "plan",
                             "trials"], stage_rows))
    rep = metrics.get("repeatability", {})
    if rep:
        parts.append("<h2>Repeatability</h2>")
        rows = []
        for name, r in rep.items():
            for mat in r["per_material"]:
                rows.append([name, mat["mu_true"], mat["mean"], mat["sd"],
                             f"{mat.get('n', r['runs'])} of {r['runs']}"])
        parts.append(_table(["object", "true mu", "mean estimate over runs",
                             "SD over runs", "runs with an estimate"], rows))
    study = metrics.get("grasp_study", {})
    if study:
        parts.append("<h2>Grasp case study</h2>")
        modes = ("uniform", "uniform_low_side", "estimated", "lcb")
        rows = []
        for name, s in study.items():
            row = [name]
            for mode in modes:
                c = s.get(mode)
                asked = max(c.get("requested", 0), c["trials"]) if c else 0
                row.append(None if not c else f"{c['success']}/{asked}" + (
                    f" ({asked - c['trials']} not planned)" if asked > c["trials"] else ""))
            rows.append(row)
        parts.append("<p>Successes of the grasps asked for per mode (a grasp the planner "
                     "did not give counts as a failure):</p>")
        parts.append(_table(["object"] + list(modes), rows))
        plans = metrics.get("plans", {})
        empty = [[name, mode, ", ".join(f"{k}: {v}" for k, v in p["rejections"].items() if v)]
                 for name, by_mode in plans.items() for mode, p in by_mode.items()
                 if not p.get("n_valid")]
        if empty:
            parts.append("<p>Plans that found no grasp, and where the candidates went:</p>")
            parts.append(_table(["object", "mode", "rejections"], empty))
        fails = metrics.get("failures", {})
        if fails:
            frows = [[name, mode, ", ".join(f"{k}: {v}" for k, v in stages.items())]
                     for name, by_mode in fails.items() for mode, stages in by_mode.items()
                     if stages]
            if frows:
                parts.append("<p>Failing stages:</p>")
                parts.append(_table(["object", "mode", "failures by stage"], frows))
    errors = metrics.get("errors", {})
    if errors:
        parts.append("<h2>Runs that failed</h2>")
        parts.append(_table(["object", "seed", "error", "message"],
                            [[n, e["seed"], e["error"], e["message"]]
                             for n, es in errors.items() for e in es]))
    for section, items in images.items():
        if items:
            parts.append(f"<h2>{html.escape(section)}</h2>")
            parts.extend(_img(p, c) for p, c in items)
    # Lets a headless browser (and the tests) tell that every image decoded.
    parts.append("<script>window.addEventListener('load',function(){var ok=0;"
                 "for(var i=0;i<document.images.length;i++){var im=document.images[i];"
                 "if(im.complete&&im.naturalWidth>0)ok++;}"
                 "document.body.setAttribute('data-images-loaded',ok);"
                 "document.body.setAttribute('data-images-total',document.images.length);"
                 "});</script>")
    parts.append("</body></html>")
    path = os.path.join(out_dir, "report.html")
    atomic_write(path, "\n".join(parts))
    return path
