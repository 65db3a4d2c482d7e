"""README.md's paper experiment block (``fgrasp experiment paper --quick``, test-sized), on
its own in a folder of its own (:func:`tests.readme_blocks.run_standalone`), so that it runs
on one of ``make test``'s workers while ``tests/test_readme.py`` runs on the other."""

import pytest

from tests.readme_blocks import run_standalone


@pytest.mark.slow
def test_readme_paper_experiment(tmp_path):
    runner = run_standalone(tmp_path, 'fgrasp experiment paper --quick -o out')
    assert (tmp_path / "out" / "report.html").is_file()
    assert (tmp_path / "out" / "metrics.json").is_file()
    print("\n".join(runner.log))
