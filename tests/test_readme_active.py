"""README.md's active exploration block (``fgrasp explore --active`` and ``fgrasp experiment
active --quick``, test-sized), on its own in a folder of its own
(:func:`tests.readme_blocks.run_standalone`), so that it runs on one of ``make test``'s
workers while ``tests/test_readme.py`` runs on the other."""

import pytest

from tests.readme_blocks import run_standalone


@pytest.mark.slow
def test_readme_active_experiment(tmp_path):
    runner = run_standalone(tmp_path, 'fgrasp experiment active --quick -o out-active')
    assert (tmp_path / "trace-cork.json").is_file()
    assert (tmp_path / "out-active" / "report.html").is_file()
    print("\n".join(runner.log))
