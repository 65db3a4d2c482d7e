"""A low curved object with no flat top gets a first stroke the simulated Panda runs.

Tuning seed 15 (never a held-out one) is a tapered tube bent 53 deg, lying, 4 cm
tall. Before the planner tested the captured surface under a stroke's ends
(``PlannerParams.max_end_tilt``, applied once the robot has refused a stroke), its
first proposals ended where the cloud turns 35-47 deg from the press: one caught on
the ridge and kept no sample, the robot refused the next (40 deg at its end), and the
areas round both refused strokes left no line anywhere ("no stroke could be run on
the object"). Now the first still fails, and the next one runs.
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
    # the first proposal (no tilt test before a refusal) fails on the ridge; the next,
    # steered to ends the cloud shows within max_end_tilt, runs: a level stroke low on
    # the flank (the refused ridge stroke's surroundings are kept clear on the top)
    assert 1 <= len(res.failed) <= 2
    s = res.steps[0]
    assert abs(s.proposal.up[2]) < 0.2                         # a side face, pressed level
    assert min(s.start[2], s.end[2]) >= 0.02 - 0.002           # not below the side floor
    part = part_index(spec, s.trace.contact_xyz, world_from_object=T, max_distance=0.006)
    mu = s.trace.f_tangential / s.trace.f_normal
    judged = 0
    for k in np.unique(part[part >= 0]):
        sel = part == k
        if sel.sum() >= 5:
            judged += 1
            # the flank turns under the level path: it reads ~13 % high
            assert np.median(mu[sel]) == pytest.approx(spec.mu[k], rel=0.2)
    assert judged >= 1
