"""The suite's file order on ``make test``'s two workers (tests/conftest.py)."""

import pytest

from .conftest import LONGEST_FIRST, ROOT_FILES


def test_every_longest_first_file_exists():
    # a renamed or split file would silently lose its early start
    missing = [path for path in LONGEST_FIRST if not (ROOT_FILES / path).is_file()]
    assert not missing, missing
    assert len(set(LONGEST_FIRST)) == len(LONGEST_FIRST)


def test_xdist_hands_out_the_files_in_collection_order(pytestconfig):
    # xdist's default re-sorts the files by their number of tests (the README test, with
    # few, came last); tests/conftest.py turns it off
    if not pytestconfig.pluginmanager.hasplugin("xdist"):
        pytest.skip("pytest-xdist is not loaded")
    assert pytestconfig.option.loadscopereorder is False
