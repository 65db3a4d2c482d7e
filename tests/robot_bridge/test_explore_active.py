import json

import pytest

from fgrasp_app.cli import main
from friction_model import EstimatedCloud, read_trace


@pytest.mark.slow
def test_fgrasp_explore_active(tmp_path, capsys):
    trace, cloud, est = tmp_path / "t.json", tmp_path / "c.ply", tmp_path / "e.ply"
    assert main(["explore", "--object", "cork_trivet", "--active", "--budget", "2",
                 "--sd-threshold", "0.001", "-o", str(trace), "--cloud", str(cloud),
                 "--estimate", str(est), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_strokes"] == 2
    assert doc["stop_reason"] == "budget"
    # every stroke's samples are in the written trace, refitted together
    assert len(read_trace(str(trace))) == sum(s["n_samples"] for s in doc["strokes"])
    assert len(EstimatedCloud.from_ply(str(est))) > 1000
    # a second stroke lowers the uncertainty on the same-colour trivet
    assert doc["area_weighted_sd"][1] < doc["area_weighted_sd"][0]
