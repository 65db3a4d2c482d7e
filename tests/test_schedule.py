"""The suite's file order on ``make test``'s two workers (tests/conftest.py)."""

import pytest


def test_every_longest_first_file_exists(longest_first, root_files):
    # a renamed or split file would silently lose its early start
    missing = [path for path in longest_first if not (root_files / path).is_file()]
    assert not missing, missing
    assert len(set(longest_first)) == len(longest_first)


def test_xdist_hands_out_the_files_in_collection_order(pytestconfig):
    # xdist's default re-sorts the files by their number of tests (the README test, with
    # few, came last); tests/conftest.py turns it off
    if not pytestconfig.pluginmanager.hasplugin("xdist"):
        pytest.skip("pytest-xdist is not loaded")
    assert pytestconfig.option.loadscopereorder is False
