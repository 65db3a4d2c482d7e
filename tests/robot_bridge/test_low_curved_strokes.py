"""A low curved object with no flat top gets a first stroke the simulated Panda runs.

Tuning seed 15 (never a held-out one) is a tapered tube bent 53 deg, lying, 4 cm
tall. Before the planner tested the captured surface under a stroke's ends
(``PlannerParams.max_end_tilt``, applied once the robot has refused a stroke), its
first proposals ended where the cloud turns 35-47 deg from the press: one caught on
the ridge and kept no sample, the robot refused the next (40 deg at its end), and the
areas round both refused strokes left no line anywhere ("no stroke could be run on
the object"). Then the planner steered the next to a level stroke low on the flank.
Now the first still fails, its start 43 deg round in the cloud, and the loop cuts it
back to the stretch the cloud lets the finger press
(:func:`friction_model.stroke_planning.trim_to_pressable`): the ridge stroke runs.
"""

import numpy as np
import pytest

from robot_bridge.active_exploration import active_estimate
from robot_bridge.objects.generator import generate_object
from robot_bridge.objects.geometry import part_index


@pytest.mark.slow
def test_the_lying_bent_tube_of_tuning_seed_15_gets_a_stroke_that_reads_its_material(
        tmp_path):
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    g = generate_object(15, tmp_path)
    with PybulletBackend(g.file, seed=15) as robot:
        T = robot.object_pose()
        spec = robot.spec
        res = active_estimate(robot, budget=1, sd_threshold=None, seed=15)
    assert len(res.steps) == 1                                 # (before: no stroke at all)
    # the first proposal (no tilt test before a refusal) fails on the ridge, and it is
    # run again cut back at the start the robot named: the same line, its end kept
    assert len(res.failed) == 1
    assert res.failed[0]["error"] == "stroke: the finger never touched the object"
    a, b = (np.asarray(res.failed[0][k]) for k in ("start", "end"))
    s = res.steps[0]
    np.testing.assert_allclose(s.end, b, atol=1e-9)
    d = (b - a) / np.linalg.norm(b - a)
    np.testing.assert_allclose(s.start - a, d * float((s.start - a) @ d), atol=1e-9)
    assert 0.0 < float((s.start - a) @ d) < 0.5 * np.linalg.norm(b - a)
    assert s.proposal.up[2] == pytest.approx(1.0)              # the top, pressed down
    part = part_index(spec, s.trace.contact_xyz, world_from_object=T, max_distance=0.006)
    mu = s.trace.f_tangential / s.trace.f_normal
    judged = 0
    for k in np.unique(part[part >= 0]):
        sel = part == k
        if sel.sum() >= 5:
            judged += 1
            # the press split on a ridge sloping a few degrees downhill reads ~12 % low
            assert np.median(mu[sel]) == pytest.approx(spec.mu[k], rel=0.2)
    assert judged >= 1
