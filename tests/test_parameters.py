"""One definition per group of parameters: the library's keyword defaults, the command
line's defaults, the service schemas' defaults and docs/parameters.md all equal the
parameter objects (friction_model.params, meshing.params, grasp_service.params)."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from fgrasp_core.params import CHOSEN, describe_groups, param
from friction_model.params import (
    ASSOCIATION,
    FILTER,
    MIXTURE,
    SUPERVOXELS,
)
from grasp_service.params import (
    COMPARE,
    METRIC,
    SAMPLER,
    SCHEMA_DEFAULTS,
    all_groups,
    parameters_markdown,
    schema_defaults,
    write_schema_defaults,
)
from meshing.params import MESHING

ROOT = Path(__file__).resolve().parents[1]


def _default(func, name):
    """The keyword default of ``func``'s parameter ``name``."""
    return inspect.signature(func).parameters[name].default


def _library_cases():
    from friction_model.association import associate
    from friction_model.estimator import FrictionEstimator
    from friction_model.filtering import (
        crop_distance,
        filter_cloud,
        ransac_plane,
        remove_outliers,
        remove_plane,
    )
    from friction_model.gmm import fit_gmm, select_gmm
    from friction_model.haptics import friction_samples
    from friction_model.pipeline import estimate_friction
    from friction_model.spatial import spatial_update
    from friction_model.supervoxels import supervoxels
    from friction_model.uncertainty import prior_cloud
    from grasp_service.client import GraspClient
    from grasp_service.compare import compare_modes
    from grasp_service.grasp_pipeline import grasp_from_cloud
    from grasp_service.hold import HoldParams
    from grasp_service.planner import plan
    from grasp_service.plots import grasp_table
    from grasp_service.quality import (
        QualityParams,
        contact_wrenches,
        ferrari_canny_l1,
        ferrari_canny_l1_batch,
    )
    from meshing.normals import estimate_normals
    from meshing.reconstruct import reconstruct_with_report
    from meshing.sizing import choose_depth, target_faces

    est = FrictionEstimator.__init__
    return {
        "filter": [
            (filter_cloud, {n: n for n in ("plane_distance", "max_distance", "outlier_k",
                                           "outlier_std")}),
            (estimate_friction, {n: n for n in ("plane_distance", "max_distance", "outlier_k",
                                                "outlier_std")}),
            (remove_plane, {"distance": "plane_distance"}),
            (ransac_plane, {"distance": "plane_distance", "n_iter": "ransac_iterations"}),
            (crop_distance, {"max_distance": "max_distance"}),
            (remove_outliers, {"k": "outlier_k", "std_ratio": "outlier_std"})],
        "supervoxels": [
            (supervoxels, {n: n for n in ("voxel_resolution", "seed_resolution",
                                          "color_importance", "spatial_importance",
                                          "normal_importance", "color_scale",
                                          "min_seed_voxels")}),
            (estimate_friction, {n: n for n in ("voxel_resolution", "seed_resolution",
                                                "color_importance", "spatial_importance",
                                                "normal_importance")}),
            (prior_cloud, {n: n for n in ("voxel_resolution", "seed_resolution")})],
        "association": [
            (estimate_friction, {"max_association_distance": "max_distance",
                                 **{n: n for n in ("min_normal_force", "edge_radius",
                                                   "edge_color_jump", "force_ratio",
                                                   "max_mu")}}),
            (est, {n: n for n in ("max_distance", "min_normal_force", "edge_radius",
                                  "edge_color_jump", "force_ratio", "max_mu")}),
            (spatial_update, {n: n for n in ("max_distance", "min_normal_force",
                                             "edge_radius", "force_ratio", "max_mu")}),
            # associate's own edge_radius, force_ratio and max_mu are off (0, None, None):
            # the low-level call filters only what it is asked to
            (associate, {n: n for n in ("max_distance", "min_normal_force",
                                        "edge_color_jump")}),
            (friction_samples, {"min_normal_force": "min_normal_force"})],
        "mixture": [
            (estimate_friction, {"max_materials": "max_materials", "max_iter": "max_iter"}),
            (est, {n: n for n in ("max_materials", "max_iter", "tol", "max_visual_points")}),
            (fit_gmm, {"max_iter": "max_iter", "tol": "tol"}),
            (select_gmm, {"max_materials": "max_materials", "max_iter": "max_iter",
                          "tol": "tol"})],
        "meshing": [
            (reconstruct_with_report, {n: n for n in ("method", "feature_size", "max_faces",
                                                      "crop_margin", "orient",
                                                      "min_component")}),
            (choose_depth, {"feature_size": "feature_size"}),
            (target_faces, {"feature_size": "feature_size"}),
            (estimate_normals, {"k": "k_normals_propagate", "orient": "orient"})],
        "sampler": [
            (plan, {n: n for n in ("n_samples", "top_k", "n_approaches")}),
            (compare_modes, {"n_samples": "n_samples", "top_k": "top_k"}),
            (grasp_from_cloud, {"n_samples": "n_samples", "top_k": "top_k"}),
            (GraspClient.plan, {"n_samples": "n_samples", "top_k": "top_k"}),
            (GraspClient.compare, {"n_samples": "n_samples", "top_k": "top_k"}),
            (GraspClient.grasp, {"n_samples": "n_samples", "top_k": "top_k"})],
        "compare": [
            (compare_modes, {"lcb_k": "lcb_k", "match_tol": "match_tol"}),
            (GraspClient.compare, {"lcb_k": "lcb_k"}),
            (grasp_table, {"tol": "match_tol"})],
        "metric": [
            (plan, {"num_edges": "num_edges", "contact_radius": "contact_radius"}),
            (QualityParams, {"num_edges": "num_edges", "contact_radius": "contact_radius"}),
            (HoldParams, {"num_edges": "num_edges", "contact_radius": "contact_radius"}),
            (ferrari_canny_l1, {"num_edges": "num_edges", "contact_radius": "contact_radius"}),
            (ferrari_canny_l1_batch, {"num_edges": "num_edges",
                                      "contact_radius": "contact_radius"}),
            (contact_wrenches, {"num_edges": "num_edges", "contact_radius": "contact_radius"})],
    }


GROUPS = {"filter": FILTER, "supervoxels": SUPERVOXELS, "association": ASSOCIATION,
          "mixture": MIXTURE, "meshing": MESHING, "sampler": SAMPLER, "metric": METRIC,
          "compare": COMPARE}


@pytest.mark.parametrize("group", sorted(GROUPS))
def test_library_defaults_are_the_parameter_objects(group):
    inst = GROUPS[group]
    cases = _library_cases()[group]
    assert cases
    for func, names in cases:
        for arg, field in names.items():
            assert _default(func, arg) == getattr(inst, field), (func.__qualname__, arg)


#: (sub-command, option dest) -> (group, parameter): every CLI default that is a parameter.
CLI_DEFAULTS = {
    ("estimate", "plane_distance"): ("filter", "plane_distance"),
    ("estimate", "max_distance"): ("filter", "max_distance"),
    ("mesh", "method"): ("meshing", "method"),
    ("mesh", "feature_size"): ("meshing", "feature_size"),
    ("mesh", "max_faces"): ("meshing", "max_faces"),
    ("mesh", "margin"): ("meshing", "crop_margin"),
    ("mesh", "orient"): ("meshing", "orient"),
    ("grasp", "method"): ("meshing", "method"),
    ("plan", "samples"): ("sampler", "n_samples"),
    ("plan", "top"): ("sampler", "top_k"),
    ("plan", "approaches"): ("sampler", "n_approaches"),
    ("grasp", "samples"): ("sampler", "n_samples"),
    ("grasp", "top"): ("sampler", "top_k"),
    ("compare", "samples"): ("sampler", "n_samples"),
    ("compare", "top"): ("sampler", "top_k"),
    ("demo", "samples"): ("sampler", "n_samples"),
    ("demo", "top"): ("sampler", "top_k"),
    ("plan", "edges"): ("metric", "num_edges"),
    ("plan", "contact_radius"): ("metric", "contact_radius"),
    ("compare", "lcb"): ("compare", "lcb_k"),
    ("compare", "match_tol"): ("compare", "match_tol"),
}


@pytest.fixture(scope="module")
def commands():
    from fgrasp_app.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.choices and "plan" in a.choices)
    return sub.choices


@pytest.mark.parametrize(("command", "dest"), sorted(CLI_DEFAULTS))
def test_cli_defaults_and_their_help_are_the_parameter_objects(commands, command, dest):
    group, name = CLI_DEFAULTS[(command, dest)]
    value = getattr(GROUPS[group], name)
    action = next(a for a in commands[command]._actions if a.dest == dest)
    assert action.default == value
    if not isinstance(value, str):  # a choice's default is marked, not restated
        assert f"default {value:g}" in action.help


def test_every_cli_group_is_checked():
    assert {g for g, _ in CLI_DEFAULTS.values()} == {"filter", "meshing", "sampler", "metric",
                                                     "compare"}


def test_mesh_help_states_the_automatic_values(commands):
    actions = {a.dest: a for a in commands["mesh"]._actions}
    assert f"default {MESHING.density_quantile:g}" in actions["trim"].help
    assert f"default {MESHING.max_gap_cells:g} Poisson cells" in actions["max_gap"].help
    assert (f"default {MESHING.k_normals_view} towards the cameras, "
            f"{MESHING.k_normals_propagate} for tangent-plane") in actions["k"].help


@pytest.mark.parametrize("message", sorted(SCHEMA_DEFAULTS))
def test_schema_defaults_are_the_parameter_objects(message):
    from grasp_service.schema import load_schema

    props = load_schema(message)["properties"]
    named = all_groups()
    for field, (group, name) in SCHEMA_DEFAULTS[message].items():
        assert props[field]["default"] == getattr(named[group], name), (message, field)


def test_schema_files_are_current(tmp_path):
    import shutil

    src = ROOT / "grasp_service" / "schemas"
    for msg in SCHEMA_DEFAULTS:
        shutil.copy(src / f"{msg}.json", tmp_path / f"{msg}.json")
    assert write_schema_defaults(tmp_path) == []
    doc = (tmp_path / "plan-request.json").read_text().replace('"default": 1000',
                                                               '"default": 999')
    (tmp_path / "plan-request.json").write_text(doc)
    assert write_schema_defaults(tmp_path) == [str(tmp_path / "plan-request.json")]
    assert '"default": 1000' in (tmp_path / "plan-request.json").read_text()


def test_schema_descriptions_state_the_mesher_values():
    from grasp_service.schema import load_schema

    for message in ("mesh-request", "grasp-request"):
        props = load_schema(message)["properties"]
        assert f"default {MESHING.density_quantile:g}" in props["density_quantile"][
            "description"]
        assert (f"default {MESHING.k_normals_view} towards the cameras, "
                f"{MESHING.k_normals_propagate} for propagation") in props["k_normals"][
            "description"]


def test_schema_defaults_cover_the_planner_and_mesher_groups():
    groups = {g for by_field in SCHEMA_DEFAULTS.values() for g, _ in by_field.values()}
    assert groups == {"sampler", "metric", "meshing", "compare"}
    assert schema_defaults()["grasp-request"]["feature_size"] == MESHING.feature_size


def test_docs_page_is_current():
    page = (ROOT / "docs" / "parameters.md").read_text()
    assert page == parameters_markdown(), (
        "docs/parameters.md is stale: python -m grasp_service.params > docs/parameters.md")


def test_docs_page_lists_every_parameter_with_a_reason():
    rows = describe_groups(all_groups())
    names = {r["group"] for r in rows}
    assert set(GROUPS) <= names
    assert {"mixture_regularization", "spatial", "colour", "hand"} <= names
    page = parameters_markdown()
    for r in rows:
        assert r["why"].strip(), (r["group"], r["name"])
        assert not r["why"].startswith("see the class docstring"), (r["group"], r["name"])
        assert r["chosen"] in CHOSEN
        assert f"| `{r['name']}` |" in page


def test_docstring_attributes_and_tuned_marks_reach_the_description():
    rows = {(r["group"], r["name"]): r for r in describe_groups(all_groups())}
    bg = rows[("mixture_regularization", "background_mu_sd")]
    assert bg["chosen"] == "tuned"
    assert "background component" in bg["why"]
    assert rows[("mixture_regularization", "shading_sd")]["chosen"] == "library"
    # a shared numpydoc entry ("max_width, min_width : float") describes both
    assert rows[("hand", "min_width")]["why"] == rows[("hand", "max_width")]["why"]
    assert rows[("hand", "max_width")]["chosen"] == "physics"


def test_param_refuses_an_unknown_origin():
    with pytest.raises(ValueError, match="chosen: expected one of"):
        param(1.0, "why", "guessed")


def test_panda_hand_width_is_defined_once():
    from grasp_service.gripper import PANDA_MAX_WIDTH, WIDTH_ROUND_OFF, PandaHand, width_refusal

    assert PandaHand().max_width == PANDA_MAX_WIDTH == 0.08
    assert width_refusal(PANDA_MAX_WIDTH + WIDTH_ROUND_OFF / 2, "the Panda") is None
    assert width_refusal(0.0, "the Panda") is None
    msg = width_refusal(0.081, "the Franka Hand")
    assert msg == ("the grasp is 81 mm wide; the Franka Hand opens 80 mm at most; the arm "
                   "did not move")
    assert width_refusal(-0.001, "the Panda").startswith("the grasp is -1 mm wide")
