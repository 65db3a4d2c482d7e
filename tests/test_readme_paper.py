"""README.md's paper experiment block (``fgrasp experiment paper --quick``, test-sized), on
its own in a folder of its own (:func:`tests.readme_blocks.run_standalone`), so that it runs
on one of ``make test``'s workers while ``tests/test_readme.py`` runs on the other. It is
also the paper study's end-to-end test: what the run writes is checked below."""

import json

import pytest

from tests.readme_blocks import run_standalone


@pytest.mark.slow
def test_readme_paper_experiment(tmp_path):
    runner = run_standalone(tmp_path, 'fgrasp experiment paper --quick -o out')
    print("\n".join(runner.log))
    out = tmp_path / "out"
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics["objects"]) == {"black_cup", "yellow_mug"}
    m = metrics["objects"]["yellow_mug"]
    for key in ("mae_explored", "mae_unexplored", "within_2sd", "sd_untouched_over_touched",
                "seconds"):
        assert key in m
    # the stroke crosses band and glaze: both are estimated well and honestly
    assert m["mae_explored"] < 0.08
    assert m["within_2sd"] > 0.85
    for name in ("black_cup", "yellow_mug"):
        study = metrics["grasp_study"][name]
        assert set(study) == {"uniform", "uniform_low_side", "estimated", "lcb"}
        # one grasp asked for (the test-sized --top 1) and run per mode; every failed
        # trial has its stage. Whether the uniform grasps on the low-friction side (the
        # mug's glaze) hold is not asserted: at the trial's 20 N the glaze carries the
        # mug's sourced 0.3 kg (test_pybullet_backend's 8 N grasps show the slip), so it
        # depends on the grasp's lever about its axis
        fails = metrics["failures"][name]
        for mode, c in study.items():
            assert sum(fails[mode].values()) == c["trials"] - c["success"], (name, mode)
            if name == "yellow_mug":
                assert (c["requested"], c["trials"]) == (1, 1), mode
                assert c["rate"] == c["success"]
        assert metrics["repeatability"][name]["runs"] == 1      # the test-sized --runs 1
    assert metrics["mesh_options"] == {}          # the fast meshing's defaults
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") >= 4
    for png in ("yellow_mug_maps.png", "yellow_mug_density.png", "yellow_mug_grasps.png",
                "grasp_success.png"):
        assert (out / png).stat().st_size > 1000
