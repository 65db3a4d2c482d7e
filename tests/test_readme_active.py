"""README.md's active exploration block (``fgrasp explore --active`` and ``fgrasp experiment
active --quick``, test-sized), on its own in a folder of its own
(:func:`tests.readme_blocks.run_standalone`), so that it runs on one of ``make test``'s
workers while ``tests/test_readme.py`` runs on the other. It is also the active study's
end-to-end test: what the run writes is checked below."""

import json

import pytest

from tests.readme_blocks import run_standalone


@pytest.mark.slow
def test_readme_active_experiment(tmp_path):
    runner = run_standalone(tmp_path, 'fgrasp experiment active --quick -o out-active')
    print("\n".join(runner.log))
    assert (tmp_path / "trace-cork.json").is_file()
    out = tmp_path / "out-active"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["partial"] is False
    study = metrics["active_study"]
    assert study["budget"] == 2                          # the test-sized --budget 2
    assert list(study["objects"]) == ["cork_trivet", "hammer"]
    rows = study["objects"]["cork_trivet"]["seeds"]
    assert [r["seed"] for r in rows] == [0]              # the test-sized --seeds 1
    s = study["objects"]["cork_trivet"]["summary"]
    assert s["active_failed"] == s["random_failed"] == []
    assert s["active_error_n"] == s["random_error_n"] == [1, 1]
    for r in rows:
        # every method scored on the same points of the one capture
        n = r["one_stroke"]["n_points"]
        assert n > 20_000
        assert {p["n_points"] for m in ("active", "random") for p in r[m]["per_stroke"]} == {n}
        # one colour, frictions 0.5 and 0.25: the colour-only map is off by ~0.125 there
        assert 0.1 < r["one_stroke_colour_only"]["mae_unexplored"] < 0.15
        assert r["one_stroke"]["within_2sd"] > 0.8
    # two strokes turned across the edge beat two random ones
    assert s["active_error"][1] < s["random_error"][1]
    assert study["cork_trivet"]["best_of_2_3_per_run"] == pytest.approx(
        [v[1] for v in study["cork_trivet"]["active_unexplored_mae_per_seed"]])
    assert list(study["grasps"]) == ["hammer"]
    assert len(metrics["targets"]) == 2
    text = (out / "report.html").read_text()
    assert "Active exploration" in text
    # each object's errors, the strokes to the floor, the hammer's grasp success
    assert text.count("data:image/png;base64,") == 4
    for png in ("active_cork_trivet.png", "active_hammer.png", "active_strokes_to_floor.png",
                "active_grasp_success.png"):
        assert (out / png).stat().st_size > 1000
