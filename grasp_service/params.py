"""The grasp planner's parameters, in one place, each with its reason, and the page that
lists every parameter of the project.

:data:`SAMPLER` (the antipodal sampler and the planner's candidate handling) and
:data:`METRIC` (the Ferrari-Canny L1 quality) hold the defaults of
:func:`grasp_service.plan`, :func:`grasp_service.compare_modes`,
:func:`grasp_service.grasp_from_cloud`, of ``fgrasp plan`` / ``compare`` / ``grasp`` and
of the service's requests (the JSON Schemas' ``default`` keywords carry the same values,
tests/test_parameters.py checks them). The fields are
:func:`fgrasp_core.params.param` fields; :func:`parameters_markdown` renders
every group of the estimator, the mesher and the planner as ``docs/parameters.md``
(``python -m grasp_service.params > docs/parameters.md`` writes it).
"""

from __future__ import annotations

from dataclasses import dataclass

from fgrasp_core.params import param

__all__ = ["SamplerParams", "MetricParams", "CompareParams", "SAMPLER", "METRIC", "COMPARE",
           "SCHEMA_DEFAULTS", "groups",
           "all_groups", "schema_defaults", "write_schema_defaults", "parameters_markdown"]


@dataclass(frozen=True)
class SamplerParams:
    """Candidate grasps: antipodal sampling, approach directions, ranking
    (:mod:`grasp_service.sampler`, :mod:`grasp_service.planner`)."""

    n_samples: int = param(
        1000, "surface points sampled as first contacts (each gives one or two candidate "
        "pairs)")
    top_k: int = param(5, "grasps returned, best first, duplicates removed")
    n_approaches: int = param(
        8, "approach directions tried about each closing axis, top-down first, every 45 deg; "
        "the first collision-free one is kept")
    duplicate_distance: float = param(
        0.004, "m: a grasp whose contacts both lie this close to a better grasp's is a "
        "duplicate (less than the 5 mm finger pad's contact radius)")
    support_clearance: float = param(
        0.002, "m the hand's boxes must stay above the support plane")
    support_tolerance: float = param(
        0.005, "m a mesh may dip below the support plane (Poisson overshoot) before it is "
        "refused as lying below it")


@dataclass(frozen=True)
class MetricParams:
    """The Ferrari-Canny L1 quality with soft-finger contacts
    (:mod:`grasp_service.quality`; :class:`grasp_service.quality.QualityParams` checks
    them)."""

    num_edges: int = param(
        8, "friction-cone edges per contact (Dex-Net and GraspIt! point contacts use 8)")
    contact_radius: float = param(
        0.005, "m: radius of the contact patch of a Panda fingertip pad pressed at ~20 N, "
        "for the soft-finger torsion (2/3) mu r_c", "physics")


@dataclass(frozen=True)
class CompareParams:
    """Uniform against estimated friction on one object (:mod:`grasp_service.compare`,
    ``fgrasp compare``, the pictures of :mod:`grasp_service.plots`)."""

    lcb_k: float = param(
        2.0, "standard deviations below the mean friction of the lower-confidence-bound mode, "
        "a two-sigma bound: under a normal model the friction is at least that with ~98 % "
        "probability")
    match_tol: float = param(
        0.005, "m: two grasps whose contacts both lie this close are the same grasp in two "
        "modes (the finger pad's contact radius)")


SAMPLER = SamplerParams()
METRIC = MetricParams()
COMPARE = CompareParams()

_PLANNING = {"n_samples": ("sampler", "n_samples"), "top_k": ("sampler", "top_k"),
             "n_approaches": ("sampler", "n_approaches"), "num_edges": ("metric", "num_edges"),
             "contact_radius": ("metric", "contact_radius")}
_MESHING = {name: ("meshing", name) for name in ("method", "feature_size", "max_faces", "orient")}
#: Request fields whose JSON Schema carries a ``default`` keyword, and the
#: ``(group, parameter)`` it is: ``{message: {field: (group, name)}}``.
SCHEMA_DEFAULTS = {"plan-request": _PLANNING,
                   "compare-request": {**_PLANNING, "lcb_k": ("compare", "lcb_k"),
                                       "match_tol": ("compare", "match_tol")},
                   "grasp-request": {**_PLANNING, **_MESHING}, "mesh-request": _MESHING}


def groups() -> dict:
    """Return ``{group name: parameter instance}`` of the grasp planner, the hand's
    dimensions (:class:`grasp_service.gripper.PandaHand`) included."""
    from .gripper import PandaHand

    return {"sampler": SAMPLER, "metric": METRIC, "compare": COMPARE, "hand": PandaHand()}


def all_groups() -> dict:
    """Return every group of the estimator, the stroke planner, the mesher and the grasp
    planner, in pipeline order."""
    from friction_model import params as estimator
    from meshing import params as mesher

    return {**estimator.groups(), **mesher.groups(), **groups()}


def schema_defaults() -> dict:
    """Return ``{message: {field: value}}``: the ``default`` each request schema's field
    must carry (:data:`SCHEMA_DEFAULTS`)."""
    named = all_groups()
    return {msg: {f: getattr(named[g], name) for f, (g, name) in by_field.items()}
            for msg, by_field in SCHEMA_DEFAULTS.items()}


def write_schema_defaults(schema_dir) -> list[str]:
    """Set the ``default`` keywords of the request schemas in ``schema_dir``
    (``grasp_service/schemas``) to :func:`schema_defaults`; return the files changed.

    Each file keeps its indentation and key order, so only the defaults change.
    """
    import json
    from pathlib import Path

    changed = []
    for msg, defaults in schema_defaults().items():
        path = Path(schema_dir) / f"{msg}.json"
        text = path.read_text()
        doc = json.loads(text)
        indent = len(text.splitlines()[1]) - len(text.splitlines()[1].lstrip())
        for name, value in defaults.items():
            doc["properties"][name]["default"] = value
        new = json.dumps(doc, indent=indent, ensure_ascii=False) + "\n"
        if new != text:
            path.write_text(new)
            changed.append(str(path))
    return changed


def _value(value) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, tuple):
        return "(" + ", ".join(_value(v) for v in value) + ")"
    return repr(value) if isinstance(value, str) else str(value)


def parameters_markdown() -> str:
    """Return ``docs/parameters.md``: one table per group, name, value, where it was
    chosen and why."""
    from fgrasp_core.params import describe_groups
    from friction_model.params import HELD_OUT_FIRST_SEED, TUNING_SEEDS

    rows = describe_groups(all_groups())
    out = ["# Parameters", "",
           "Every tuned constant of friction-grasp, generated from the parameter objects "
           "(`friction_model.params`, `meshing.params`, `grasp_service.params`) by "
           "`python -m grasp_service.params > docs/parameters.md`; tests/test_parameters.py "
           "fails when this page is stale. The library's keyword defaults, the command "
           "line's defaults and the service schemas' defaults are read from the same "
           "objects.", "",
           "*chosen*: `library` - set on the fifteen library objects before the generated "
           "objects existed; `physics` - follows from the robot, the sensor or the method; "
           f"`tuned` - chosen by `benchmarks/tune_generalise.py` on the generated objects of "
           f"seeds {TUNING_SEEDS.start}-{TUNING_SEEDS.stop - 1} (held-out reports start at "
           f"seed {HELD_OUT_FIRST_SEED}).", ""]
    group = None
    for r in rows:
        if r["group"] != group:
            group = r["group"]
            out += ["", f"## {group}", "", "| name | value | chosen | why |",
                    "|---|---|---|---|"]
        why = " ".join(r["why"].split()).replace("|", "\\|")
        out.append(f"| `{r['name']}` | `{_value(r['value'])}` | {r['chosen']} | {why} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    """``python -m grasp_service.params [--schemas]``: print docs/parameters.md, or set
    the request schemas' defaults (:func:`write_schema_defaults`)."""
    import argparse
    import sys
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m grasp_service.params",
                                 description=main.__doc__.split(":")[0])
    ap.add_argument("--schemas", action="store_true",
                    help="write the defaults into grasp_service/schemas/*-request.json")
    args = ap.parse_args(argv)
    if args.schemas:
        for path in write_schema_defaults(Path(__file__).parent / "schemas"):
            print(f"wrote {path}", file=sys.stderr)
    else:
        sys.stdout.write(parameters_markdown())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
