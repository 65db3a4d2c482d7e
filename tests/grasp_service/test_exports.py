import numpy as np

from grasp_service.exports import to_graspnet, to_moveit
from grasp_service.planner import plan
from tests.grasp_service.friction_meshes import two_material_box


def test_graspnet_rows_follow_its_convention():
    r = plan(two_material_box(), n_samples=300, top_k=4, seed=0)
    rows = to_graspnet(list(r.grasps), object_id=7)
    assert rows.shape == (len(r.grasps), 17)
    for g, row in zip(r.grasps, rows, strict=True):
        R = row[4:13].reshape(3, 3)
        np.testing.assert_allclose(R[:, 0], g.pose[:3, 2])   # approach
        np.testing.assert_allclose(R[:, 1], g.pose[:3, 1])   # closing axis
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
        assert row[0] == g.quality
        assert row[1] == g.width
        assert row[16] == 7
        np.testing.assert_allclose(row[13:16], g.pose[:3, 3])


def test_moveit_shape():
    r = plan(two_material_box(), n_samples=300, top_k=2, seed=0)
    msgs = to_moveit(list(r.grasps))
    g = r.grasps[0]
    m = msgs[0]
    assert m["grasp_quality"] == g.quality
    pos = m["grasp_pose"]["pose"]["position"]
    np.testing.assert_allclose([pos["x"], pos["y"], pos["z"]], g.pose[:3, 3])
    v = m["pre_grasp_approach"]["direction"]["vector"]
    np.testing.assert_allclose([v["x"], v["y"], v["z"]], g.pose[:3, 2])
    assert m["grasp_posture"]["points"][0]["positions"] == [g.width / 2] * 2
