"""The grasp study: does the hold margin predict the rotate-and-hold trial, and does
ranking by it drop fewer objects than ranking by Ferrari-Canny?

For every object and seed (``seed`` moves the camera noise, the stroke and the
planner's sampling), the robot side runs in pybullet and everything else
through the grasp service, as a user would:

1. capture, one stroke (the library's, jittered by the seed), ``estimate``, ``mesh``;
2. **calibration**: plan with ``estimated`` (every valid candidate, up to the
   service's 200), and execute a sample stratified over the whole Ferrari-Canny
   range (equal-count quality bins), not only the best;
3. **comparison**: the top five by ``uniform:<mu>`` (a generic guess, 0.5, with
   no ground truth anywhere), by ``estimated`` quality, by ``lcb:2``, by
   ``hold`` and by ``p_hold``; the paper's low-friction-side selection (uniform
   grasps whose contacts both lie on the lowest-friction material, chosen by
   ground truth) is kept as a labelled sanity check, never as the comparison.

The planner is given the object's mass (a robot weighs what it picks up; the
library's masses cite their sources); the centre of mass is the mesh's
(uniform density), never the simulator's. Each distinct grasp is executed
once per run and its result shared by every set that contains it. Every trial
counts, unreachable ones included (a failure with its reason), and a run that
fails (a stroke the arm cannot make, a service error) is recorded.

:func:`run_grasp_study` returns the JSON-ready metrics; ``grasp_commands``
writes them with the figures and the report.
"""

from __future__ import annotations

import base64
import json
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from fgrasp_core.checks import InputError
from grasp_service.grasp import Grasp, grasps_from_dicts
from robot_bridge.objects.library import load_object
from robot_bridge.objects.strokes import hand_placed_stroke, hand_press_direction

from .grasp_stats import reliability_bins, roc_auc, stratified_sample, success_cell
from .runner import select_low_side, shifted_stroke

__all__ = ["StudyConfig", "run_grasp_study", "read_journal", "summarise", "study_targets",
           "RANKINGS", "SANITY", "QUICK_OBJECTS"]

#: The sanity check's label: the paper's selection, built to fail.
SANITY = "uniform_low_side"
#: ``--quick``: a mug (the paper's case study) and the hammer (the object that twists).
QUICK_OBJECTS = ("yellow_mug", "hammer")
_POOL = 200   # the service's max_top_k: every valid candidate of a plan, up to this
# An object whose first this many seeds give no grasp in any plan is not run further
# (flat objects under the approach cone): the skipped seeds are listed in the metrics.
_SKIP_AFTER = 2
# Trials that failed before the object was in the hand (what the hold margin does not model).
_BEFORE_HAND = ("unreachable", "approach", "close")


@dataclass(frozen=True)
class StudyConfig:
    """Parameters of the study.

    Attributes
    ----------
    seeds : int
        Runs per object (seeds 0 .. seeds-1).
    n_candidates : int
        Samples per plan.
    top : int
        Grasps per ranking.
    calibration : int
        Grasps of the stratified sample executed per run.
    strata : int
        Quality bins of the stratified sample.
    uniform_mu : float
        The baseline's single friction guess (Dex-Net's style of one value per object).
    lcb_k : float
    max_tilt : float
        Largest approach angle from straight down, rad (as the paper experiment).
    grasp_force : float
        N, the trial's and the hold model's grip force.
    views : int
    torsion_radius, patch_radius : float or None
        The hold model's finger (m), as identified on generated objects by
        :func:`finger_check.finger_check` before the study; None: the planner's
        defaults (the soft point finger of the Ferrari-Canny metric).
    torsion_model : {"uniform", "patch"} or None
        The hold model's torsion levers with that finger (``torsion_radius`` the
        full pad's with ``patch``), chosen by the finger check; None: ``uniform``
        when ``torsion_radius`` is given (the request's rule).
    """

    seeds: int = 5
    n_candidates: int = 1000
    top: int = 5
    calibration: int = 8
    strata: int = 8
    uniform_mu: float = 0.5
    lcb_k: float = 2.0
    max_tilt: float = 0.6
    grasp_force: float = 20.0
    views: int = 3
    torsion_radius: float | None = None
    patch_radius: float | None = None
    torsion_model: str | None = None

    def finger(self) -> dict:
        """Return the plan options of the identified finger (empty: the defaults)."""
        return {k: v for k, v in (("torsion_radius", self.torsion_radius),
                                  ("patch_radius", self.patch_radius),
                                  ("torsion_model", self.torsion_model)) if v is not None}

    def rankings(self) -> dict[str, dict]:
        """Return ``{label: plan options}`` of the compared rankings (``p_hold_soft``: p_hold
        with the planner's default soft point finger instead of the identified one)."""
        f = self.finger()
        return {f"uniform:{self.uniform_mu:g}": {"friction": f"uniform:{self.uniform_mu:g}",
                                                **f},
                "estimated": {"friction": "estimated", **f},
                f"lcb:{self.lcb_k:g}": {"friction": f"lcb:{self.lcb_k:g}", **f},
                "hold": {"friction": "estimated", "rank": "hold", **f},
                "p_hold": {"friction": "estimated", "rank": "p_hold", **f},
                "p_hold_soft": {"friction": "estimated", "rank": "p_hold"}}


#: Labels of the compared rankings with the default configuration.
RANKINGS = tuple(StudyConfig().rankings())


def _key(g: Grasp) -> tuple:
    return tuple(np.round(np.concatenate([g.pose[:3].ravel(), g.contacts.ravel()]), 6))


def _row(g: Grasp, trial, soft: Grasp | None = None) -> dict:
    row = {"quality": float(g.quality), "hold": g.hold, "p_hold": g.p_hold,
           "mu": [float(v) for v in g.contact_mu],
           "mu_var": [float(v) for v in g.contact_mu_var], "success": bool(trial.success),
           "stage": trial.stage.value, "reason": trial.reason,
           "displacement": float(trial.displacement),
           "position": [float(v) for v in g.pose[:3, 3]],
           "approach": [float(v) for v in g.pose[:3, 2]],
           # enough to re-score the grasp offline with another hold model (same trial)
           "contacts": np.round(g.contacts, 6).tolist(), "normals": np.round(g.normals, 6).tolist(),
           "pose": np.round(g.pose, 6).tolist()}
    if soft is not None:
        row["hold_soft"], row["p_hold_soft"] = soft.hold, soft.p_hold
    return row


def _perceive(robot, spec, client, seed: int, config: StudyConfig):
    """Capture, stroke, estimate and mesh; return the mesh PLY bytes and the estimate's
    materials."""
    T = robot.object_pose()
    cloud = robot.capture(config.views)
    start, end = shifted_stroke(spec, T, seed)
    try:   # the experimenter's stroke, pressed into the face under it
        trace = robot.explore(start, end,
                              press_direction=hand_press_direction(spec, start, end, T))
    except InputError:  # the jittered stroke is out of reach: the library's own
        start, end, press = hand_placed_stroke(spec, T)
        trace = robot.explore(start, end, press_direction=press)
    est = client.estimate(cloud.to_ply(), trace, seed=seed)
    mesh = client.mesh(est.data)
    return T, mesh.data, est.header.get("summary", {}).get("materials", [])


def _one_run(name: str, seed: int, client, backend_factory, config: StudyConfig) -> dict:
    spec = load_object(name)
    t0 = time.perf_counter()
    with backend_factory(name, seed) as robot:
        T, mesh_ply, materials = _perceive(robot, spec, client, seed, config)
        common = dict(n_samples=config.n_candidates, seed=seed, max_tilt=config.max_tilt,
                      object_mass=spec.mass, grip_force=config.grasp_force)
        t_plan = time.perf_counter()
        pool_doc = client.plan(mesh_ply, friction="estimated", top_k=_POOL, **common,
                               **config.finger())
        pool = grasps_from_dicts(pool_doc)
        sets: dict[str, list[Grasp]] = {}
        summaries = {}
        for label, opts in config.rankings().items():
            if label == "estimated":
                doc = pool_doc
            else:
                uniform = opts.get("friction", "").startswith("uniform")
                doc = client.plan(mesh_ply, top_k=_POOL if uniform else config.top,
                                  **opts, **common)
            grasps = grasps_from_dicts(doc)
            if label.startswith("uniform"):
                sets[SANITY] = select_low_side(spec, T, grasps, config.top)
            sets[label] = grasps[:config.top]
            summaries[label] = {"n_valid": doc.get("n_valid"),
                                "rejections": doc.get("rejections", {}),
                                "hold_summary": doc.get("hold_summary", {})}
        plan_s = time.perf_counter() - t_plan
        rng = np.random.default_rng([seed, 18])
        cal = stratified_sample([g.quality for g in pool], config.calibration,
                                config.strata, rng) if pool else np.zeros(0, dtype=np.int64)
        soft = _soft_scores(mesh_ply, [pool[i] for i in cal], spec.mass, config)
        todo: dict[tuple, Grasp] = {}
        for g in [pool[i] for i in cal] + [g for gs in sets.values() for g in gs]:
            todo.setdefault(_key(g), g)
        t_trials = time.perf_counter()
        results = {}
        for k, g in todo.items():
            robot.reset(seed)
            results[k] = robot.execute(g, grasp_force=config.grasp_force)
        trials_s = time.perf_counter() - t_trials
    return {"object": spec.name, "seed": seed, "mass_kg": spec.mass,
            "materials_estimated": [m.get("mu") for m in materials],
            "object_mass": pool_doc.get("object_mass"), "n_valid": pool_doc.get("n_valid", 0),
            "rejections": pool_doc.get("rejections", {}), "plans": summaries,
            "calibration": [_row(pool[i], results[_key(pool[i])], sg)
                            for i, sg in zip(cal, soft, strict=True)],
            "sets": {label: [_row(g, results[_key(g)]) for g in gs]
                     for label, gs in sets.items()},
            "distinct_trials": len(todo),
            "seconds": {"total": time.perf_counter() - t0, "plan": plan_s, "trials": trials_s},
            # the mesh planned on (binary PLY, base64), so the trials can be re-scored with
            # another hold model offline (benchmarks/tune_hold.py rescore-study)
            "mesh_ply_b64": base64.b64encode(mesh_ply).decode("ascii")}


def _soft_scores(mesh_ply: bytes, grasps: list[Grasp], mass: float, config: StudyConfig):
    """Return the grasps re-scored with the default soft point finger (the hold model as the
    Ferrari-Canny metric's contact), for the calibration of both fingers on the same trials."""
    if not grasps:
        return []
    from grasp_service.hold import HoldParams
    from grasp_service.hold_scores import score_grasps
    from meshing.friction_mesh import FrictionMesh

    scored, _ = score_grasps(FrictionMesh.from_ply(mesh_ply), grasps, object_mass=mass,
                             params=HoldParams(grip_force=config.grasp_force))
    return scored


def run_grasp_study(client, backend_factory, objects, config: StudyConfig = StudyConfig(), *,
                    progress: bool = False, finger_mus=(0.3, 0.6), finger_patch: bool = True,
                    journal: str | None = None) -> dict:
    """Run the study on ``objects`` (library names or object files); return the metrics.

    Parameters
    ----------
    client : GraspClient
    backend_factory : callable
        ``backend_factory(name, seed) -> RobotBackend`` (context manager).
    objects : sequence of str
    config : StudyConfig
    progress : bool
        A progress bar on stderr (when it is a terminal) and a line per run.
    finger_mus : sequence of float
        Frictions of the torsion bars of :func:`finger_check.finger_check`, run first to
        identify the hold model's finger on generated objects (it replaces
        ``config``'s ``torsion_radius``, ``patch_radius`` and ``torsion_model``);
        empty: no check, the finger ``config`` gives.
    finger_patch : bool
        The finger check also runs its strip and cylinder trials
        (:func:`finger_check.patch_check`) and chooses the torsion model by them.
    journal : str, optional
        A JSON-lines file: the finger check and every run are appended to it as they
        finish (the raw material of :func:`summarise`; an existing file is replaced).
    """
    from tqdm import tqdm

    from grasp_service.schema import ServiceError

    t_all = time.perf_counter()
    log = open(journal, "w") if journal else None  # closed after the last run, or on error

    def record(kind: str, doc) -> None:
        if log is not None:
            log.write(json.dumps({"kind": kind, "doc": doc}) + "\n")
            log.flush()

    try:
        finger = None
        if len(finger_mus):
            from dataclasses import replace

            from .finger_check import finger_check

            finger = finger_check(mus=tuple(finger_mus), grasp_force=config.grasp_force,
                                  patch=finger_patch)
            config = replace(config, **finger["fitted_finger"])
            record("finger_check", finger)
            if progress:
                print(f"finger identified on generated objects: {finger['fitted_finger']}",
                      file=sys.stderr)
        runs, failed, skipped = [], [], []
        bar = tqdm(total=len(objects) * config.seeds, desc="grasp study", unit="run",
                   file=sys.stderr, disable=not (progress and sys.stderr.isatty()))
        for name in objects:
            empty = 0
            for seed in range(config.seeds):
                if empty >= _SKIP_AFTER and seed >= _SKIP_AFTER:
                    skipped.append({"object": name, "seed": seed,
                                    "reason": f"no grasp in any plan of seeds 0-{_SKIP_AFTER - 1}"})
                    bar.update(1)
                    continue
                try:
                    run = _one_run(name, seed, client, backend_factory, config)
                    runs.append(run)
                    record("run", run)
                    no_grasp = not run["n_valid"] and not any(run["sets"].values())
                    empty = empty + 1 if no_grasp else 0
                    if progress:
                        print(_run_line(run), file=sys.stderr)
                except (InputError, ServiceError, RuntimeError) as exc:
                    failed.append({"object": name, "seed": seed, "error": type(exc).__name__,
                                   "message": str(exc)})
                    record("failed", failed[-1])
                    print(f"{name} seed {seed}: {type(exc).__name__}: {exc}", file=sys.stderr)
                bar.update(1)
        bar.close()
    finally:
        if log is not None:
            log.close()
    metrics = summarise(runs, failed, config)
    metrics["skipped_runs"] = skipped
    metrics["finger_check"] = finger
    from grasp_service.hold import HoldParams

    hp = HoldParams()   # the service's p_hold model (chosen by benchmarks/tune_hold.py)
    metrics["p_hold_model"] = {"com_spread": hp.com_spread, "mu_model_sd": hp.mu_model_sd,
                               "n_com": hp.n_com, "n_draws": hp.n_draws,
                               "material_com": hp.material_com,
                               "density_range": list(hp.density_range)}
    metrics["seconds_total"] = round(time.perf_counter() - t_all, 1)
    return metrics


def read_journal(folder) -> tuple[dict, list[dict]]:
    """Return a full study's identified finger and its runs with calibration trials, from
    ``folder/runs.jsonl`` (the ``journal`` of :func:`run_grasp_study`), for re-scoring its
    trials offline (each run keeps its mesh, ``mesh_ply_b64``).

    Raises
    ------
    InputError
        No such journal, or one without a finger check or without runs that kept their
        meshes and calibration trials.
    """
    import os

    path = os.path.join(os.fspath(folder), "runs.jsonl")
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file (the runs.jsonl of fgrasp experiment grasps "
                         f"-o DIR)", field="study", code="missing")
    finger, runs = None, []
    with open(path) as fh:
        for line in fh:
            doc = json.loads(line)
            if doc["kind"] == "finger_check":
                finger = doc["doc"]["fitted_finger"]
            elif doc["kind"] == "run" and doc["doc"]["calibration"]:
                runs.append(doc["doc"])
    if finger is None or not runs or any("mesh_ply_b64" not in r for r in runs):
        raise InputError(f"{path}: needs a full study's journal, with its finger check and the "
                         f"runs' meshes and calibration trials", field="study", code="format")
    return finger, runs


def _run_line(run: dict) -> str:
    cells = " ".join(f"{k}={sum(r['success'] for r in v)}/{len(v)}"
                     for k, v in run["sets"].items())
    cal = run["calibration"]
    return (f"{run['object']} seed {run['seed']}: {run['n_valid']} valid, calibration "
            f"{sum(r['success'] for r in cal)}/{len(cal)}; {cells} "
            f"({run['seconds']['total']:.0f} s)")


def _auc_block(rows) -> dict:
    """AUCs of the scores, and ``p_hold_ranking``: of the order the p_hold ranking uses
    (p_hold, ties broken by hold); ``p_hold_decided``: the share of trials whose
    p_hold is 0 or 1 (ties the plain AUC counts half); ``p_hold_brier`` and
    ``p_hold_log_loss`` (p_hold clipped to [0.001, 0.999]): its calibration."""
    y = [r["success"] for r in rows]
    out = {k: roc_auc([r[key] for r in rows], y)
           for k, key in (("hold", "hold"), ("p_hold", "p_hold"), ("ferrari_canny", "quality"),
                          ("hold_soft", "hold_soft"), ("p_hold_soft", "p_hold_soft"))
           if all(key in r for r in rows)}
    if rows and all(r.get("p_hold") is not None and r.get("hold") is not None for r in rows):
        p = np.array([r["p_hold"] for r in rows], dtype=np.float64)
        h = np.array([r["hold"] for r in rows], dtype=np.float64)
        from scipy.stats import rankdata

        key = rankdata(p, "dense") * (len(rows) + 1) + rankdata(h, "dense")  # (p, hold) order
        out["p_hold_ranking"] = roc_auc(key, y)
        out["p_hold_decided"] = float(np.mean((p == 0.0) | (p == 1.0)))
        yy = np.asarray(y, dtype=np.float64)
        q = np.clip(p, 1e-3, 1 - 1e-3)
        out["p_hold_brier"] = float(np.mean((p - yy) ** 2))
        out["p_hold_log_loss"] = float(-np.mean(yy * np.log(q) + (1 - yy) * np.log(1 - q)))
    return {**out, "n_success": int(sum(y)), "n_fail": int(len(y) - sum(y))}


def summarise(runs: list[dict], failed: list[dict], config: StudyConfig) -> dict:
    """Return the study's metrics from its runs (see the module docstring)."""
    labels = [*config.rankings(), SANITY]
    cal = [dict(r, object=run["object"], seed=run["seed"])
           for run in runs for r in run["calibration"]]
    per_object: dict[str, dict] = {}
    for run in runs:
        o = per_object.setdefault(run["object"], {"runs": 0, "runs_without_grasp": 0,
                                                  "mass_kg": run["mass_kg"], "sets": {},
                                                  "calibration": [], "hold_messages": [],
                                                  "rejections_without_grasp": [],
                                                  "by_seed": {}})
        o["runs"] += 1
        if not run["n_valid"]:
            o["runs_without_grasp"] += 1
            o["rejections_without_grasp"].append(run["rejections"])
        for label in labels:
            o["sets"].setdefault(label, []).extend(r["success"] for r in run["sets"][label])
        o["calibration"].extend(run["calibration"])
        o["by_seed"][str(run["seed"])] = {
            label: success_cell(r["success"] for r in run["sets"][label]) for label in labels}
        o["hold_messages"].append({"seed": run["seed"], **run["plans"]["p_hold"]["hold_summary"]})
    out_objects = {}
    for name, o in per_object.items():
        out_objects[name] = {
            "runs": o["runs"], "runs_without_grasp": o["runs_without_grasp"],
            "mass_kg": o["mass_kg"],
            "success": {label: success_cell(o["sets"].get(label, [])) for label in labels},
            "calibration": success_cell(r["success"] for r in o["calibration"]),
            "auc": _auc_block(o["calibration"]),
            "by_seed": o["by_seed"],
            "p_hold_replies": o["hold_messages"],
            "rejections_without_grasp": o["rejections_without_grasp"]}
    success = {label: success_cell(s for o in per_object.values()
                                   for s in o["sets"].get(label, []))
               for label in labels}
    auc = _auc_block(cal)
    stages: dict[str, int] = {}
    for r in cal:
        if not r["success"]:
            stages[r["stage"]] = stages.get(r["stage"], 0) + 1
    return {
        "description": "",
        "config": asdict(config),
        "trials": len(cal),
        "trials_all": int(sum(run["distinct_trials"] for run in runs)),
        "auc": auc,
        "auc_reachable": _auc_block([r for r in cal if r["stage"] != "unreachable"]),
        "auc_in_hand": _auc_block([r for r in cal if r["stage"] not in _BEFORE_HAND]),
        "success": success,
        "sanity_check": SANITY,
        "per_object": out_objects,
        "reliability": reliability_bins([r["p_hold"] for r in cal], [r["success"] for r in cal]),
        "brier_p_hold": (float(np.mean([(r["p_hold"] - r["success"]) ** 2 for r in cal]))
                         if cal else None),
        "calibration_failures_by_stage": stages,
        "calibration_trials": cal,
        "runs": [{k: run[k] for k in ("object", "seed", "n_valid", "object_mass",
                                      "materials_estimated", "distinct_trials", "seconds")}
                 for run in runs],
        "failed_runs": failed,
    }


def study_targets(metrics: dict, *, quick: bool) -> list[tuple[str, bool, str]]:
    """Return the study's targets as ``(statement, met, measured)``."""
    out = []
    auc = metrics["auc"]
    ap, af = auc.get("p_hold"), auc.get("ferrari_canny")

    def f(v):
        return "n/a" if v is None else f"{v:.3f}"

    out.append(("AUC of p_hold against the simulated outcome >= 0.9",
                ap is not None and ap >= 0.9, f"{f(ap)} over {metrics['trials']} trials"))
    out.append(("AUC of p_hold above Ferrari-Canny's in the same run",
                ap is not None and af is not None and ap > af,
                f"p_hold {f(ap)}, hold {f(auc.get('hold'))}, Ferrari-Canny {f(af)}"))
    worse, graspable = [], []
    for name, o in metrics["per_object"].items():
        p, e = o["success"]["p_hold"], o["success"]["estimated"]
        if p["trials"] or e["trials"]:
            graspable.append(name)
            if p["success"] < e["success"]:
                worse.append(f"{name} {p['success']}/{p['trials']} vs {e['success']}/{e['trials']}")
    out.append(("top five by p_hold succeed at least as often as top five by estimated quality "
                "on every object", not worse,
                f"{len(graspable)} objects with grasps" + (f"; worse on: {', '.join(worse)}"
                                                           if worse else "")))
    sp, se = metrics["success"]["p_hold"], metrics["success"]["estimated"]
    out.append(("... and strictly more often summed over the library",
                sp["success"] > se["success"],
                f"p_hold {sp['success']}/{sp['trials']} vs estimated "
                f"{se['success']}/{se['trials']}"))
    ham = metrics["per_object"].get("hammer")
    if ham is not None:
        ok_seeds, notes = 0, []
        for reply in ham["p_hold_replies"]:
            cell = ham["by_seed"][str(reply["seed"])]["p_hold"]
            says_none = reply.get("predicted_to_hold") == 0
            ok_seeds += cell["success"] >= 3 or says_none
            notes.append(f"seed {reply['seed']}: {cell['success']}/{cell['trials']}"
                         + (", reply: none predicted to hold" if says_none else ""))
        out.append(("hammer: top five by p_hold hold >= 3/5, or the reply says none is predicted "
                    "to hold (every seed)", ok_seeds == len(notes) and len(notes) > 0,
                    "; ".join(notes)))
    limit = 300 if quick else None
    if limit is not None:
        out.append(("--quick under 5 minutes", metrics["seconds_total"] <= limit,
                    f"{metrics['seconds_total']:.0f} s"))
    need = 40 if quick else 200
    out.append((f"at least {need} calibration trials", metrics["trials"] >= need,
                str(metrics["trials"])))
    return out
