"""Readers and writers of friction_model facing hostile or careless input: the PLY header
validator, declared sizes against the bytes present, the trace reader, the output policy."""

import os
import stat

import numpy as np
import pytest

from fgrasp_core.checks import InputError, clip
from fgrasp_core.fileio import (
    atomic_write,
    check_output,
    check_output_dir,
    removing_new_dirs,
)
from fgrasp_core.ply import read_ply, read_ply_header, write_ply
from friction_model.haptics import read_trace

XYZ = b"property float x\nproperty float y\nproperty float z\n"


def _ply(body: bytes, fmt=b"ascii") -> bytes:
    return b"ply\nformat " + fmt + b" 1.0\n" + body


@pytest.mark.parametrize(("header", "match"), [
    (b"element vertex 1_000_001\n" + XYZ, r"line 3: bad element line .*plain digits"),
    (b"element vertex -1\n" + XYZ, r"line 3: bad element line"),
    (b"element vertex\n" + XYZ, r"line 3: bad element line"),
    (b"element vertex 1\nproperty float\n", r"line 4: unknown property type"),
    (b"element vertex 1\nproperty list float int v\n", r"line 4: bad list property"),
    (b"element vertex 1\n" + XYZ + b"property float x\n", r"'x' appears twice"),
    (b"element vertex 1\n" + XYZ + b"element vertex 1\n" + XYZ, r"'vertex' is declared twice"),
    (b"element junk 5\n", r"'junk' declares 5 rows but no properties"),
    (b"element junk 999999999999\n", r"999999999999 rows, more than the limit"),
    (b"property float x\n", r"property before any element"),
    (b"elephant 3\n", r"unknown header keyword 'elephant'"),
])
def test_header_lines_are_validated(header, match):
    with pytest.raises(InputError, match=match):
        read_ply(_ply(header + b"end_header\n0 0 0\n"))


def test_header_needs_magic_format_and_end():
    with pytest.raises(InputError, match="must start with 'ply'"):
        read_ply(b"PLY\n")
    with pytest.raises(InputError, match="no end_header"):
        read_ply(b"ply\nformat ascii 1.0\nelement vertex 1\n" + XYZ)
    with pytest.raises(InputError, match="no 'format' line"):
        read_ply(b"ply\nelement vertex 1\n" + XYZ + b"end_header\n0 0 0\n")
    with pytest.raises(InputError, match="unsupported format"):
        read_ply(_ply(b"element vertex 1\n" + XYZ + b"end_header\n", fmt=b"binary_middle"))


def test_declared_sizes_are_checked_against_the_bytes_present():
    v = np.zeros(3)
    good = write_ply({"x": v, "y": v, "z": v}, np.array([[0, 1, 2]]))
    assert read_ply(good).faces.tolist() == [[0, 1, 2]]
    with pytest.raises(InputError, match=r"element 'face' declares 1 rows of 13 bytes, but "
                                         r"only 12 bytes follow"):
        read_ply(good[:-1])
    huge = good.replace(b"element vertex 3", b"element vertex 2000000000")
    with pytest.raises(InputError, match=r"declares 2000000000 rows of 24 bytes.*truncated"):
        read_ply(huge)
    with pytest.raises(InputError, match=r"declares 2 rows of 3 values, but the file holds "
                                         r"only 4 values"):
        read_ply(_ply(b"element vertex 2\n" + XYZ + b"end_header\n1 2 3\n4"))
    with pytest.raises(InputError, match=r"face indices out of range for 3 vertices"):
        read_ply(good.replace(bytes([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]),
                              bytes([3, 0, 0, 0, 0, 1, 0, 0, 0, 9, 0, 0, 0])))


def test_ascii_values_must_be_numbers_of_their_type():
    head = b"element vertex 1\n" + XYZ + b"property uchar red\nend_header\n"
    assert read_ply(_ply(head + b"1 2 3 255\n")).vertex["red"].tolist() == [255]
    with pytest.raises(InputError, match=r"property .red. row 0: 256 is not a uint8"):
        read_ply(_ply(head + b"1 2 3 256\n"))
    with pytest.raises(InputError, match=r"row 0: b'1_0' is not a number"):
        read_ply(_ply(head + b"1_0 2 3 4\n"))
    faces = (b"element vertex 3\n" + XYZ + b"element face 1\nproperty list uchar int vi\n"
             b"end_header\n0 0 0\n1 0 0\n0 1 0\n")
    assert read_ply(_ply(faces + b"3 0 1 2\n")).faces.tolist() == [[0, 1, 2]]
    with pytest.raises(InputError, match=r"row 0: only triangle faces .* has 4 indices"):
        read_ply(_ply(faces + b"4 0 1 2 0\n"))


def test_service_limits_count_with_the_same_header_reader():
    from grasp_service.schema import ErrorCode, Limits, ServiceError, check_blob_limits

    v = np.zeros(3)
    good = write_ply({"x": v, "y": v, "z": v}, np.array([[0, 1, 2]]))
    assert read_ply_header(good).counts() == {"vertex": 3, "face": 1}
    bypass = good.replace(b"element face 1", b"element face 1_000_001")
    with pytest.raises(ServiceError, match="plain digits") as ei:
        check_blob_limits(bypass, Limits(), field="mesh", kind="mesh")
    assert ei.value.code == ErrorCode.MALFORMED
    with pytest.raises(ServiceError, match="1000001 faces, more than the limit") as ei:
        check_blob_limits(good.replace(b"element face 1", b"element face 1000001"), Limits(),
                          field="mesh", kind="mesh")
    assert ei.value.code == ErrorCode.TOO_LARGE


def test_trace_reader_refuses_bad_bytes_and_numbers(tmp_path):
    p = tmp_path / "t.json"
    p.write_bytes(b'{"contact_xyz": [[0, 0, 0]], "f_tangential": [1], "f_normal": [\xff], '
                  b'"t": [0]}')
    with pytest.raises(InputError, match=r"t.json: not UTF-8 text \(byte 63, line 1 column 64"):
        read_trace(str(p))
    p.write_bytes(b'{"contact_xyz": [[0, 0, 0]], "f_tangential": [1], "f_normal": [1'
                  + b"0" * 400 + b'], "t": [0]}')
    with pytest.raises(InputError, match=r"number of 401 characters"):
        read_trace(str(p))
    p.write_bytes(b'{"contact_xyz": [[0, 0, 0]], "f_tangential": [1], "f_normal": [1e999], '
                  b'"t": [0]}')
    with pytest.raises(InputError, match=r"f_normal\[0\] is 1e999") as ei:
        read_trace(str(p))
    assert ei.value.field == "f_normal[0]"


def test_messages_are_clipped():
    assert clip("x" * 50, 100) == "x" * 50
    assert clip("x" * 5000, 100).endswith("... (4940 more characters)")
    assert len(str(InputError("y" * 10_000_000))) < 2100


def test_atomic_write_gives_the_mode_open_would(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write(tmp_path / "new.txt", "a")
        assert stat.S_IMODE(os.stat(tmp_path / "new.txt").st_mode) == 0o644
        (tmp_path / "kept.txt").write_text("old")
        os.chmod(tmp_path / "kept.txt", 0o640)
        atomic_write(tmp_path / "kept.txt", "new")
        assert stat.S_IMODE(os.stat(tmp_path / "kept.txt").st_mode) == 0o640
        assert (tmp_path / "kept.txt").read_text() == "new"
    finally:
        os.umask(old)


def test_output_policy(tmp_path):
    f = tmp_path / "out.ply"
    check_output(f, force=False, option="-o")
    f.write_text("keep me")
    with pytest.raises(InputError, match=r"-o .*out.ply: exists; pass --force") as ei:
        check_output(f, force=False, option="-o")
    assert (ei.value.field, ei.value.code) == ("o", "exists")
    check_output(f, force=True, option="-o")
    with pytest.raises(InputError, match="is a directory"):
        check_output(tmp_path, force=True, option="--png")
    with pytest.raises(InputError, match="does not exist"):
        check_output(tmp_path / "no" / "x.png", force=True, option="--png")
    check_output_dir(tmp_path / "new", force=False)
    with pytest.raises(InputError, match="directory exists and is not empty"):
        check_output_dir(tmp_path, force=False)
    check_output_dir(tmp_path, force=True)
    with pytest.raises(InputError, match="is a file"):
        check_output_dir(f, force=True)


def _fail_in(out, *dirs, write=False):
    with removing_new_dirs(*dirs):
        (out / "sub").mkdir(parents=True)
        if write:
            (out / "partial.json").write_text("{}")
        raise RuntimeError("failed")


def test_a_failed_command_leaves_no_new_folder(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError, match="failed"):
        _fail_in(out, out, tmp_path)
    assert not out.exists()
    assert tmp_path.exists()  # it existed before: never removed
    with pytest.raises(RuntimeError, match="failed"):
        _fail_in(out, out, write=True)
    assert (out / "partial.json").exists()  # a folder with a file in it stays
