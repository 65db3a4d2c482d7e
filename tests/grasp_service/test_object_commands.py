"""``fgrasp objects put|get|list|delete``: what is checked before any service is asked."""

import pytest

from fgrasp_app.cli import main


@pytest.mark.parametrize(("argv", "message"), [
    (["objects", "put", "mug", "mug.ply"], "the store is the service's; add --remote"),
    (["objects", "list"], "usage: fgrasp objects list --remote"),
    (["objects", "put", "mug", "--remote"], "objects put: give MESH.ply"),
    (["objects", "get", "--remote"], "objects get: give ID"),
    (["objects", "list", "extra", "--remote"], "unexpected argument 'extra'"),
    (["objects", "delete", "mug", "-o", "x.ply", "--remote"], "-o is for 'get' only"),
    (["objects", "put", "mug", "absent.ply", "--remote"], "absent.ply: no such file"),
    (["objects", "get", "bad id!", "--remote"], "not a valid object id"),
    (["objects", "yellow_mug", "x", "y"], "only 'put' takes a MESH.ply"),
])
def test_store_actions_are_checked_before_connecting(argv, message, tmp_path, monkeypatch,
                                                     capsys):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert err.count("\n") == 1       # one line


def test_put_refuses_a_file_that_is_not_a_ply(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mug.obj").write_text("o mug\n")
    assert main(["objects", "put", "mug", "mug.obj", "--remote"]) == 2
    assert "PLY friction mesh" in capsys.readouterr().err
