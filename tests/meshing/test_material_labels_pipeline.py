"""The estimator labels each object point with its colour-friction component, and the label
survives the estimated cloud's PLY and meshing (what the planner's material parts need)."""

import numpy as np

from friction_model import EstimatedCloud, estimate_friction
from meshing import reconstruct
from tests.friction_model.friction_scenes import three_material_scene


def test_three_bands_get_three_labels_that_follow_the_bands_onto_the_mesh():
    scene, trace, label_fn = three_material_scene(n_object=6000)
    est, summary = estimate_friction(scene.cloud, trace, seed=0)
    label = est.cloud.extra["material"]
    assert label.dtype == np.int32
    assert label.shape == (len(est),)
    truth = label_fn(est.cloud.xyz)
    # each true band is (almost) one label, and different bands different labels
    major = [np.bincount(label[truth == b]).argmax() for b in range(3)]
    assert len(set(major)) == 3
    for b in range(3):
        assert np.mean(label[truth == b] == major[b]) > 0.9
    # the label travels through the estimated cloud's PLY
    back = EstimatedCloud.from_ply(est.to_ply())
    np.testing.assert_array_equal(back.cloud.extra["material"], label)
    # and onto the faces
    fm = reconstruct(back, depth=6)
    assert fm.face_material is not None
    assert set(np.unique(fm.face_material)) <= set(np.unique(label))
