"""Suite-wide pytest configuration: the longest test files are collected first.

``make test`` runs the suite on two workers with ``--dist loadfile``: each file goes whole
to one worker, in collection order. The README test alone runs for minutes, so collected
last (its place in path order) it would start when the other worker has nothing left to
take. Starting the longest files first (longest-processing-time-first scheduling) keeps both
workers busy to the end. Only the order changes; every test still runs.

pytest-xdist re-sorts the files by their number of tests before it hands them out
(``--loadscope-reorder``, its default), which would undo this order: the README test, with
few tests, came near the end, so one worker ran it alone for minutes. ``pytest_configure``
turns that off (``--no-loadscope-reorder``), so the files go out in the order below.
"""

from __future__ import annotations

from pathlib import Path

import pytest

#: The repository's root: LONGEST_FIRST's paths are relative to it.
ROOT_FILES = Path(__file__).resolve().parents[1]

#: Test files that take the longest (seconds of test time on the 2-core machine, the sum of
#: ``pytest --durations=0`` over the file's tests with both workers busy), longest first.
#: A file not listed keeps its place after these. The README's two experiments run in
#: files of their own (``tests/readme_blocks.py``), so no one file holds a worker for
#: minutes.
LONGEST_FIRST = (
    "tests/test_readme.py",                              # ~85 s: run blocks, trials
    "tests/test_readme_active.py",                       # ~80 s
    "tests/robot_bridge/test_pybullet_backend.py",       # ~70 s
    "tests/test_readme_paper.py",                        # ~60 s
    "tests/robot_bridge/test_active.py",                 # ~55 s
    "tests/robot_bridge/test_object_files.py",           # ~50 s
    "tests/robot_bridge/test_franka_sim.py",             # ~45 s
    "tests/robot_bridge/test_stroke_posture.py",         # ~45 s
    "tests/grasp_service/test_service.py",               # ~45 s
    "tests/robot_bridge/test_hardware.py",               # ~40 s
    "tests/grasp_service/test_client.py",                # ~25 s
    "tests/robot_bridge/test_generator.py",              # ~25 s
    "tests/friction_model/test_stroke_planning.py",      # ~20 s
    "tests/fgrasp_app/test_generalise.py",               # ~15 s
    "tests/robot_bridge/test_driver_protocol.py",        # ~15 s
    "tests/grasp_service/test_grasp_pipeline.py",        # ~15 s
    "tests/fuzz/test_fuzz.py",                           # ~15 s
    "tests/fgrasp_app/test_experiment.py",               # ~15 s
)


@pytest.fixture
def longest_first() -> tuple[str, ...]:
    """The files started first (LONGEST_FIRST), for the test of the schedule."""
    return LONGEST_FIRST


@pytest.fixture
def root_files() -> Path:
    """The repository's root (ROOT_FILES), for the test of the schedule."""
    return ROOT_FILES


def pytest_configure(config):
    # the controller hands the files out in collection order (see the module docstring)
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(session, config, items):
    rank = {path: i for i, path in enumerate(LONGEST_FIRST)}
    root = str(config.rootpath)

    def key(item):
        path = str(item.path)
        rel = path[len(root) + 1:] if path.startswith(root) else path
        return rank.get(rel, len(LONGEST_FIRST))

    items.sort(key=key)   # stable: tests keep their order inside a file and among the rest
