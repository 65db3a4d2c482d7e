"""A low curved object with no flat top gets a first stroke the simulated Panda runs.

Tuning seed 15 (never a held-out one) is a tapered tube bent 53 deg, lying, 4 cm
tall. Before the planner tested the captured surface under a stroke's ends
(``PlannerParams.max_end_tilt``), its first proposals ended where the cloud turns
35-47 deg from the press: one caught on the ridge and kept no sample, the robot
refused the next (40 deg at its end), and the areas round both refused strokes left
no line anywhere ("no stroke could be run on the object").
"""

import numpy as np
import pytest

from robot_bridge.active_exploration import active_estimate
from robot_bridge.objects.generator import generate_object
from robot_bridge.objects.geometry import part_index


@pytest.mark.slow
def test_the_lying_bent_tube_of_tuning_seed_15_gets_a_top_stroke_that_reads_its_materials(
        tmp_path):
    from robot_bridge.sim.pybullet_backend import PybulletBackend

    g = generate_object(15, tmp_path)
    with PybulletBackend(g.file, seed=15) as robot:
        T = robot.object_pose()
        spec = robot.spec
        res = active_estimate(robot, budget=1, sd_threshold=None, seed=15)
    assert len(res.steps) == 1
    assert not res.failed                                    # the first proposal ran
    s = res.steps[0]
    assert s.proposal.up[2] == pytest.approx(1.0)            # on the top, pressed down
    top = float(res.cloud.xyz[:, 2].max())
    assert min(s.start[2], s.end[2]) > top - 0.012           # along the ridge, not its flank
    part = part_index(spec, s.trace.contact_xyz, world_from_object=T, max_distance=0.006)
    mu = s.trace.f_tangential / s.trace.f_normal
    judged = 0
    for k in np.unique(part[part >= 0]):
        sel = part == k
        if sel.sum() >= 5:
            judged += 1
            # the press split on a ridge sloping 2-4 deg downhill reads about 12 % low
            assert np.median(mu[sel]) == pytest.approx(spec.mu[k], rel=0.2)
    assert judged == 2                                         # both materials read
