import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from fgrasp_app.experiment.figures import plot_repeatability, plot_success_rates
from fgrasp_app.experiment.report import write_metrics, write_report

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _metrics():
    obj = {"materials_true": 2, "materials_found": 2, "materials_touched": 1,
           "mae_explored": 0.01, "mae_unexplored": 0.03, "within_2sd": 0.95,
           "sd_untouched_over_touched": 4.2, "seconds": 12.0, "n_points": 100,
           "stage_seconds": {"capture": 1.0, "explore": 2.0}, "all_materials_touched": False}
    return {"description": "test", "objects": {"yellow_mug": obj},
            "repeatability": {"yellow_mug": {"runs": 2, "per_material": [
                {"mu_true": 0.1, "mean": 0.11, "sd": 0.01}]}},
            "grasp_study": {"yellow_mug": {"uniform": {"success": 2, "trials": 5},
                                           "estimated": {"success": 5, "trials": 5}}},
            "failures": {"yellow_mug": {"uniform": {"rotate": 3}}}}


@pytest.fixture
def report(tmp_path):
    m = _metrics()
    d1 = tmp_path / "density.png"
    plot_repeatability([np.array([0.1, 0.12, 0.9]), np.array([0.11, 0.88])],
                       np.array([0.1, 0.9]), d1)
    d2 = tmp_path / "bars.png"
    plot_success_rates(m["grasp_study"], d2)
    path = write_report(str(tmp_path), m, images={"A": [(str(d1), "density")],
                                                  "B": [(str(d2), "bars")]},
                        targets=[("a target", True, "0.01"), ("another", False, "2")])
    write_metrics(m, str(tmp_path))
    return path


def test_report_is_self_contained(report, tmp_path):
    text = open(report).read()
    assert text.count("data:image/png;base64,") == 2
    assert not re.search(r"""(src|href)=["'](https?:|//|file:)""", text)
    assert "NOT met" in text
    assert "yellow_mug" in text
    assert "5/5" in text
    assert json.loads((tmp_path / "metrics.json").read_text())["objects"]["yellow_mug"]


def test_metrics_refuse_nan(tmp_path):
    with pytest.raises(ValueError, match="Out of range float"):
        write_metrics({"x": float("nan")}, str(tmp_path))


@pytest.mark.skipif(CHROMIUM is None, reason="make test installs Debian's chromium")
def test_report_renders_in_headless_chromium(report, tmp_path):
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
             "--virtual-time-budget=5000"]
    dom = subprocess.run(flags + ["--dump-dom", f"file://{report}"], capture_output=True,
                         text=True, timeout=120).stdout
    loaded = re.search(r'data-images-loaded="(\d+)"', dom)
    total = re.search(r'data-images-total="(\d+)"', dom)
    assert loaded, dom[:500]
    assert total, dom[:500]
    assert int(total.group(1)) == 2
    assert int(loaded.group(1)) == 2
    shot = tmp_path / "shot.png"
    subprocess.run(flags + [f"--screenshot={shot}", "--window-size=1200,2000",
                            f"file://{report}"], capture_output=True, timeout=120)
    from matplotlib.image import imread

    img = imread(str(shot))
    assert img.shape[0] > 500
    assert img.std() > 0.02  # not a blank page
