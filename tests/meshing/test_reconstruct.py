from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fgrasp_core.checks import InputError
from friction_model.pointcloud import PointCloud
from meshing import FrictionMesh, reconstruct, reconstruct_with_report
from meshing.reconstruct import MIN_POINTS, cloud_friction
from tests.meshing.meshing_clouds import BOTTOM, TOP, box_cloud, cylinder_cloud, sphere_cloud

DEPTH = 6


@pytest.fixture(scope="module")
def sphere():
    cloud, truth = sphere_cloud(3000)
    fmesh, report = reconstruct_with_report(cloud, depth=DEPTH)
    return cloud, truth, fmesh, report


@pytest.fixture(scope="module")
def box_on_table():
    cloud, truth = box_cloud(4000)
    fmesh, report = reconstruct_with_report(cloud, depth=DEPTH)
    return cloud, truth, fmesh, report


@pytest.fixture(scope="module")
def cylinder():
    cloud, truth = cylinder_cloud(4000)
    return cloud, truth, reconstruct(cloud, depth=DEPTH)


def _surface_error(fmesh, truth):
    return np.abs(truth.sdf(fmesh.mesh.vertices))


def _cloud_to_mesh(cloud, fmesh):
    # Distance to a dense sample of the faces (21 points each) bounds the distance
    # to the surface from above, within a fraction of a face.
    tri = fmesh.mesh.triangles
    u, v = np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 1, 6))
    keep = u + v <= 1.0
    u, v = u[keep], v[keep]
    pts = (tri[:, None, 0] + u[None, :, None] * (tri[:, None, 1] - tri[:, None, 0])
           + v[None, :, None] * (tri[:, None, 2] - tri[:, None, 0])).reshape(-1, 3)
    return cKDTree(pts).query(cloud.xyz)[0]


def test_sphere_lies_on_true_surface(sphere):
    cloud, truth, fmesh, _ = sphere
    err = _surface_error(fmesh, truth)
    assert err.max() < 1.5e-3            # r = 50 mm, Poisson cells ~1.7 mm at depth 6
    assert np.median(err) < 5e-4
    back = _cloud_to_mesh(cloud, fmesh)
    assert np.percentile(back, 95) < 2.5e-3
    assert isinstance(fmesh, FrictionMesh)


def test_box_and_cylinder_lie_on_true_surface(box_on_table, cylinder):
    _, truth, fmesh, _ = box_on_table
    err = _surface_error(fmesh, truth)
    # Poisson rounds the 90-degree edges and extrapolates the unseen bottom a
    # little: allow more there, but the bulk must sit on the faces.
    assert np.percentile(err, 90) < 1.5e-3
    assert err.max() < 6e-3
    c_cloud, c_truth, c_mesh = cylinder
    c_err = _surface_error(c_mesh, c_truth)
    assert np.percentile(c_err, 90) < 1.5e-3
    assert c_err.max() < 6e-3
    assert np.percentile(_cloud_to_mesh(c_cloud, c_mesh), 95) < 2.5e-3


@pytest.mark.parametrize("which", ["sphere", "box_on_table", "cylinder"])
def test_faces_far_from_boundary_take_their_material(which, request):
    cloud, truth, fmesh = request.getfixturevalue(which)[:3]
    z = fmesh.mesh.triangles_center[:, 2]
    far_top = z > truth.boundary_z + 0.004
    far_bottom = z < truth.boundary_z - 0.004
    assert far_top.sum() > 100
    assert far_bottom.sum() > 100
    np.testing.assert_array_equal(fmesh.face_mu[far_top], TOP[0])
    np.testing.assert_array_equal(fmesh.face_mu_var[far_top], TOP[1])
    np.testing.assert_array_equal(fmesh.face_mu[far_bottom], BOTTOM[0])
    np.testing.assert_array_equal(fmesh.face_mu_var[far_bottom], BOTTOM[1])


def test_every_face_value_is_the_nearest_cloud_value(sphere):
    cloud, _, fmesh, _ = sphere
    assert set(np.unique(fmesh.face_mu)) <= set(np.unique(cloud.extra["mu"]))
    idx = cKDTree(cloud.xyz).query(fmesh.mesh.triangles_center)[1]
    np.testing.assert_array_equal(fmesh.face_mu, cloud.extra["mu"][idx])
    np.testing.assert_array_equal(fmesh.face_mu_var, cloud.extra["mu_var"][idx])


@pytest.mark.parametrize("which", ["sphere", "box_on_table", "cylinder"])
def test_face_normals_point_outward(which, request):
    _, truth, fmesh = request.getfixturevalue(which)[:3]
    m = fmesh.mesh
    # Outward: stepping along the face normal increases the signed distance.
    eps = 5e-4
    up = truth.sdf(m.triangles_center + eps * m.face_normals)
    down = truth.sdf(m.triangles_center - eps * m.face_normals)
    outward = up > down
    assert outward.mean() > 0.99


def test_crop_never_exceeds_bounds_plus_margin():
    cloud, _ = box_cloud(3000, seed=3)
    lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
    for margin in (0.005, 0.001, 0.0):
        fmesh, report = reconstruct_with_report(cloud, depth=DEPTH, crop_margin=margin,
                                                density_quantile=0.0)
        v = fmesh.mesh.vertices
        assert (v >= lo - margin).all()
        assert (v <= hi + margin).all()
    # Without a trim, the last (zero-margin) crop is what removes Poisson's
    # extrapolation past the data (the closed bottom below the table).
    assert report.n_faces_cropped > 0


def test_density_trimming_removes_faces():
    cloud, _ = sphere_cloud(2500, seed=5, visible_above=0.03)   # bottom unseen
    full, rep_full = reconstruct_with_report(cloud, method="screened", depth=DEPTH,
                                             density_quantile=0.0, crop_margin=1.0)
    trimmed, rep_trim = reconstruct_with_report(cloud, method="screened", depth=DEPTH,
                                                density_quantile=0.2, crop_margin=1.0)
    assert rep_full.n_faces_trimmed == 0
    assert rep_trim.n_faces_trimmed > 0
    assert trimmed.n_faces < full.n_faces
    # Trimming removes what has least support: the invented, unseen bottom.
    assert np.mean(full.mesh.vertices[:, 2] < 0.02) > np.mean(trimmed.mesh.vertices[:, 2] < 0.02)


def test_camera_view_mesh_is_open_but_center_and_rho_are_sensible(box_on_table):
    cloud, truth, fmesh, report = box_on_table
    assert report.normals_estimated
    assert report.mu_source == "cloud"
    c, rho = fmesh.center, fmesh.rho
    assert np.isfinite(c).all()
    assert (c > truth.lo).all()
    assert (c < truth.hi).all()
    half_diag = 0.5 * np.linalg.norm(truth.hi - truth.lo)
    assert 0.6 * half_diag < rho < 1.5 * half_diag


def test_given_normals_are_used_and_results_repeat():
    cloud, truth = sphere_cloud(1500, seed=2, with_normals=True)
    a, rep_a = reconstruct_with_report(cloud, depth=5)
    b, _ = reconstruct_with_report(cloud, depth=5)
    assert not rep_a.normals_estimated
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    np.testing.assert_array_equal(a.mesh.faces, b.mesh.faces)
    assert set(rep_a.timing) == {"normals", "poisson", "trim", "crop", "clean", "decimate",
                                 "transfer"}
    assert rep_a.orient == "given"
    assert np.abs(truth.sdf(a.mesh.vertices)).max() < 3e-3


def test_explicit_friction_overrides_cloud_and_default_fills_in():
    cloud, _ = sphere_cloud(1500, seed=4)
    n = len(cloud)
    over = reconstruct(cloud, depth=5, mu=np.full(n, 0.7), mu_var=np.full(n, 0.5),
                       default_mu=0.3)
    assert (over.face_mu == 0.7).all()
    assert (over.face_mu_var == 0.5).all()
    bare = PointCloud(cloud.xyz, cloud.rgb)
    dflt = reconstruct(bare, depth=5, default_mu=0.3)
    assert (dflt.face_mu == 0.3).all()
    assert (dflt.face_mu_var == 0.0).all()


def test_estimated_cloud_attributes_are_read():
    cloud, _ = sphere_cloud(1500, seed=4)
    n = len(cloud)
    est = SimpleNamespace(xyz=cloud.xyz, normals=None, extra={},
                          mu=np.full(n, 0.9), mu_var=np.full(n, 0.02))
    mu, var, source = cloud_friction(est, n)
    assert source == "cloud"
    assert (mu == 0.9).all()
    assert (var == 0.02).all()
    nomv = PointCloud(cloud.xyz, cloud.rgb, extra={"mu": np.full(n, 0.4)})
    mu, var, _ = cloud_friction(nomv, n)
    assert (mu == 0.4).all()
    assert (var == 0.0).all()


# ---------------------------------------------------------------- bad input

def _bare(xyz, **extra):
    xyz = np.asarray(xyz, float)
    return PointCloud(xyz, np.full((len(xyz), 3), 0.5), extra=extra)


def test_empty_cloud_is_refused():
    with pytest.raises(InputError, match=r"empty \(0 points\)"):
        reconstruct(_bare(np.zeros((0, 3))), default_mu=0.5)


def test_too_few_points_says_how_many_are_needed():
    xyz = np.random.default_rng(0).uniform(0, 0.05, (MIN_POINTS - 1, 3))
    with pytest.raises(InputError, match=f"needs at least {MIN_POINTS} points, got "
                                         f"{MIN_POINTS - 1}"):
        reconstruct(_bare(xyz), default_mu=0.5)


def test_nan_coordinates_are_refused():
    xyz = np.random.default_rng(0).uniform(0, 0.05, (500, 3))
    xyz[7] = np.nan
    with pytest.raises(InputError, match="NaN"):
        reconstruct(SimpleNamespace(xyz=xyz, extra={}), default_mu=0.5)
    with pytest.raises(InputError, match="NaN"):
        PointCloud(xyz, np.full((500, 3), 0.5))


def test_nan_friction_is_refused():
    cloud, _ = sphere_cloud(500)
    mu = cloud.extra["mu"].copy()
    mu[3] = np.nan
    with pytest.raises(InputError, match="mu: 1 entries are NaN"):
        reconstruct(cloud, mu=mu)


def test_missing_mu_names_property_and_fgrasp_estimate():
    cloud, _ = sphere_cloud(500)
    with pytest.raises(InputError, match=r"no per-point 'mu' property.*fgrasp estimate.*"
                                         r"default_mu") as info:
        reconstruct(PointCloud(cloud.xyz, cloud.rgb))
    assert info.value.field == "mu"
    assert info.value.code == "missing"


def test_negative_friction_is_refused():
    cloud, _ = sphere_cloud(500)
    with pytest.raises(InputError, match=r"mu: friction coefficients must be >= 0"):
        reconstruct(cloud, mu=-cloud.extra["mu"])
    with pytest.raises(InputError, match=r"mu_var: friction coefficients must be >= 0"):
        reconstruct(cloud, mu_var=np.full(len(cloud), -1.0))
    with pytest.raises(InputError, match=r"default_mu: friction coefficients must be >= 0"):
        reconstruct(PointCloud(cloud.xyz, cloud.rgb), default_mu=-0.1)


def test_wrong_length_friction_is_refused():
    cloud, _ = sphere_cloud(500)
    with pytest.raises(InputError, match=r"mu: expected \(500,\) array, got \(3,\)"):
        reconstruct(cloud, mu=[0.1, 0.2, 0.3])


def test_cloud_in_millimetres_is_refused():
    cloud, _ = sphere_cloud(500)
    mm = PointCloud(cloud.xyz * 1000.0, cloud.rgb, extra=dict(cloud.extra))
    with pytest.raises(InputError, match=r"cloud: object is .* m across.*millimetres") as info:
        reconstruct(mm)
    assert info.value.code == "units"
    assert info.value.field == "xyz"
    tiny = PointCloud(cloud.xyz * 0.02, cloud.rgb, extra=dict(cloud.extra))
    with pytest.raises(InputError, match=r"smaller than 5 mm; units must be metres"):
        reconstruct(tiny)


def test_reconstruction_with_no_faces_left_is_refused():
    cloud, _ = sphere_cloud(500, seed=1)
    with pytest.raises(InputError, match=r"reconstruction produced no faces"):
        reconstruct(cloud, method="screened", depth=5, density_quantile=0.9999)
    with pytest.raises(InputError, match=r"no faces after trimming.*trimmed"):
        reconstruct(cloud, depth=5, max_gap=1e-7)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"depth": 0}, r"depth: expected an integer octree depth in 1\.\.12"),
    ({"depth": 13}, r"depth: expected an integer"),
    ({"depth": 6.5}, r"depth: expected an integer"),
    ({"density_quantile": 1.0}, r"density_quantile \(--trim\): expected a fraction"),
    ({"density_quantile": -0.1}, r"density_quantile"),
    ({"crop_margin": -0.001}, r"crop_margin: expected a distance >= 0"),
    ({"orient": "inward"}, r"orient: expected one of"),
    ({"min_component": 2.0}, r"min_component: expected a fraction"),
    ({"n_threads": 0}, r"n_threads: expected -1 \(all cores\) or an integer >= 1"),
    ({"method": "marching"}, r"method: expected one of \('grid', 'screened'\)"),
    ({"density_quantile": 0.1}, r"trims method 'screened' only"),
    ({"method": "screened", "max_gap": 0.01}, r"max_gap trims method 'grid' only"),
    ({"max_gap": -1.0}, r"max_gap: expected a distance > 0 m"),
    ({"max_faces": 10}, r"max_faces: expected 'auto', None or a face count"),
    ({"max_faces": "many"}, r"max_faces: expected 'auto', None or a face count"),
    ({"feature_size": 5.0}, r"feature_size: expected a length in \[0.0005, 0.05\] m"),
    ({"orient": "view"}, r"orient 'view': needs the camera viewpoints"),
])
def test_bad_options_are_refused(kwargs, match):
    cloud, _ = sphere_cloud(500)
    with pytest.raises(InputError, match=match):
        reconstruct(cloud, **kwargs)


def test_non_cloud_is_refused():
    with pytest.raises(InputError, match="expected a PointCloud, got ndarray"):
        reconstruct(np.zeros((500, 3)))


def test_estimated_cloud_object_is_accepted():
    from friction_model.estimated_cloud import EstimatedCloud

    cloud, _ = sphere_cloud(1500, seed=4)
    n = len(cloud)
    plain = PointCloud(cloud.xyz, cloud.rgb)
    est = EstimatedCloud(plain, np.full(n, 0.9), np.full(n, 0.02), np.zeros(n, np.int64),
                         np.zeros(n, bool))
    fm, report = reconstruct_with_report(est, depth=5)
    assert report.mu_source == "cloud"
    assert (fm.face_mu == 0.9).all()
    assert (fm.face_mu_var == 0.02).all()
    # Through its PLY form too (what 'fgrasp estimate' writes).
    back = reconstruct(PointCloud.from_ply(est.to_ply()), depth=5)
    np.testing.assert_array_equal(back.face_mu, np.float32(0.9))


def test_cloud_normals_can_be_ignored():
    cloud, _ = sphere_cloud(800, seed=7, with_normals=True)
    flipped = PointCloud(cloud.xyz, cloud.rgb, -cloud.normals, dict(cloud.extra))
    _, rep = reconstruct_with_report(flipped, depth=5, use_cloud_normals=False)
    assert rep.normals_estimated
    bad = PointCloud(cloud.xyz, cloud.rgb, 2 * cloud.normals, dict(cloud.extra))
    with pytest.raises(InputError, match=r"not unit length.*drop the nx/ny/nz"):
        reconstruct(bad, depth=5)
    fm = reconstruct(bad, depth=5, use_cloud_normals=False)
    assert fm.n_faces > 0


def test_camera_view_of_the_mug_keeps_the_rubber_band():
    from meshing.examples import MUG_RADIUS, two_material_mug
    from tests.meshing.meshing_clouds import camera_view_of

    mug = two_material_mug(band_mu=1.0, body_mu=0.1, band_var=0.01, body_var=0.0025)
    cams = np.array([[0.35, 0.0, 0.3], [-0.2, 0.3, 0.3]])
    cloud = camera_view_of(mug, cams, 20000)
    fm, report = reconstruct_with_report(cloud, depth=7, viewpoints=cams)
    assert not fm.mesh.is_watertight
    # Close to the true surface: nearest distance to a dense sample of it.
    import trimesh
    dense, _ = trimesh.sample.sample_surface(mug.mesh, 200000, seed=1)
    err = cKDTree(dense).query(fm.mesh.vertices)[0]
    assert np.percentile(err, 95) < 3e-3
    c = fm.mesh.triangles_center
    outer = np.hypot(c[:, 0], c[:, 1]) > MUG_RADIUS - 2e-3
    band = outer & (c[:, 2] > 0.045) & (c[:, 2] < 0.06)
    body = outer & ((c[:, 2] < 0.035) | (c[:, 2] > 0.07))
    assert band.sum() > 200
    assert np.mean(fm.face_mu[band] == 1.0) > 0.99
    assert np.mean(fm.face_mu[body] == 0.1) > 0.99
    assert 0.03 < fm.center[2] < 0.08
