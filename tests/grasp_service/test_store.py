"""ObjectStore: atomic writes, strict ids, survival across instances."""

import os

import pytest
import trimesh

from fgrasp_core.checks import InputError
from grasp_service.store import ObjectStore, check_object_id
from meshing.friction_mesh import FrictionMesh


@pytest.fixture
def mesh():
    m = trimesh.creation.box(extents=(0.05, 0.04, 0.03))
    return FrictionMesh.uniform(m, 0.4, 0.01)


def test_put_get_round_trip(tmp_path, mesh):
    store = ObjectStore(tmp_path)
    info = store.put("box-1", mesh.to_ply())
    assert (info.id, info.n_faces, info.n_vertices) == ("box-1", 12, 8)
    back = store.get("box-1")
    assert back.n_faces == 12
    assert back.face_mu == pytest.approx(0.4)
    assert store.get_bytes("box-1") == mesh.to_ply()
    assert [i.id for i in store.list()] == ["box-1"]


def test_survives_a_new_store_instance(tmp_path, mesh):
    ObjectStore(tmp_path).put("a", mesh.to_ply())
    assert ObjectStore(tmp_path).exists("a")


@pytest.mark.parametrize("bad", ["../x", "a/b", "", ".hidden", "a" * 65, "x*", "a b", "/abs",
                                 "ü", None, 3])
def test_bad_ids_are_refused(tmp_path, bad):
    store = ObjectStore(tmp_path)
    with pytest.raises(InputError, match="not a valid object id"):
        store.path(bad)
    with pytest.raises(InputError, match="not a valid object id"):
        check_object_id(bad)


def test_every_valid_id_stays_inside(tmp_path):
    store = ObjectStore(tmp_path)
    for oid in ["a", "A.b-c_d", "0" * 64, "x..y", "a."]:
        assert store.path(oid).parent == store.root


def test_put_validates_the_mesh(tmp_path):
    store = ObjectStore(tmp_path)
    with pytest.raises(InputError, match="not a PLY|PLY"):
        store.put("bad", b"not a ply at all")
    assert not store.exists("bad")
    assert list(store.root.iterdir()) == []  # no temporary file left behind


def test_replace_is_atomic_and_leaves_no_temp(tmp_path, mesh):
    store = ObjectStore(tmp_path)
    store.put("m", mesh.to_ply())
    key1 = store.stat_key("m")
    other = FrictionMesh.uniform(trimesh.creation.box(extents=(0.02, 0.02, 0.02)), 0.9)
    store.put("m", other.to_ply())
    assert store.get("m").face_mu == pytest.approx(0.9)
    assert store.stat_key("m") != key1
    assert [p.name for p in store.root.iterdir()] == ["m.ply"]


def test_failed_write_keeps_the_old_object(tmp_path, mesh, monkeypatch):
    store = ObjectStore(tmp_path)
    store.put("m", mesh.to_ply())

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="No space"):
        store.put("m", mesh.to_ply(), validate=False)
    monkeypatch.undo()
    assert store.get_bytes("m") == mesh.to_ply()
    assert [p.name for p in store.root.iterdir()] == ["m.ply"]


def test_missing_objects(tmp_path):
    store = ObjectStore(tmp_path)
    with pytest.raises(InputError, match="'nope' is not stored") as ei:
        store.get_bytes("nope")
    assert ei.value.code == "not_found"
    with pytest.raises(InputError, match="not stored"):
        store.info("nope")
    with pytest.raises(InputError, match="not stored"):
        store.stat_key("nope")
    assert store.delete("nope") is False


def test_delete(tmp_path, mesh):
    store = ObjectStore(tmp_path)
    store.put("m", mesh.to_ply())
    assert store.delete("m") is True
    assert store.list() == []


def test_list_ignores_temp_and_foreign_files(tmp_path, mesh):
    store = ObjectStore(tmp_path)
    store.put("m", mesh.to_ply())
    (store.root / ".m.123.tmp").write_bytes(b"half")
    (store.root / "notes.txt").write_text("x")
    assert [i.id for i in store.list()] == ["m"]
