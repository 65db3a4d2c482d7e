"""The one zenoh config builder every session of the project uses."""

import json
import socket

import pytest

from fgrasp_core.errors import InputError
from fgrasp_core.zenoh import check_endpoints, open_session, zenoh_config


def _get(conf, path):
    return json.loads(conf.get_json(path))


def test_the_embedded_default_is_a_peer_that_scouts_nothing():
    conf = zenoh_config()
    assert _get(conf, "mode") == "peer"
    assert _get(conf, "scouting/multicast/enabled") is False


def test_endpoints_and_mode_replace_the_configs_when_given():
    conf = zenoh_config(mode="client", listen=[], connect=["tcp/127.0.0.1:7511"])
    assert _get(conf, "mode") == "client"
    assert _get(conf, "listen/endpoints") == []
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7511"]


def test_a_file_a_dict_and_inline_json5_give_the_same_config(tmp_path):
    text = '{mode: "peer", listen: {endpoints: ["tcp/127.0.0.1:7512"]}}'
    path = tmp_path / "z.json5"
    path.write_text(text)
    as_dict = {"mode": "peer", "listen": {"endpoints": ["tcp/127.0.0.1:7512"]}}
    for source in (str(path), text, as_dict):
        assert _get(zenoh_config(source), "listen/endpoints") == ["tcp/127.0.0.1:7512"]
    # an explicit endpoint still wins over the file's
    assert _get(zenoh_config(str(path), listen=["tcp/127.0.0.1:7513"]),
                "listen/endpoints") == ["tcp/127.0.0.1:7513"]


@pytest.mark.parametrize(("endpoints", "message"), [
    ("tcp/127.0.0.1:7447", "expected a list of endpoints, got one string"),
    (["127.0.0.1:7447"], "is not a zenoh endpoint like 'tcp/127.0.0.1:7448'"),
    (["tcp/127.0.0.1:0x10"], "is not a zenoh endpoint"),
    (["tcp/127.0.0.1:70000"], "is not a zenoh endpoint"),
    ([7447], "is not a zenoh endpoint"),
])
def test_bad_endpoints_are_refused_naming_the_field(endpoints, message):
    with pytest.raises(InputError, match=message) as err:
        zenoh_config(connect=endpoints)
    assert err.value.field == "connect"
    with pytest.raises(InputError, match=message):
        check_endpoints(endpoints, "listen")


def test_a_config_zenoh_cannot_load_names_the_file(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{mode: "nonsense"}')
    with pytest.raises(InputError, match=r"config .*bad.json5: cannot load zenoh config") as err:
        zenoh_config(str(bad))
    assert err.value.field == "config"
    assert "unknown variant `nonsense`" in str(err.value)
    assert ".rs:" not in str(err.value)
    with pytest.raises(InputError, match="cannot read|no such file|does not exist"):
        zenoh_config(str(tmp_path / "missing.json5"))
    with pytest.raises(InputError, match="the inline config: cannot load zenoh config"):
        zenoh_config('{mode: "nonsense"}')


def test_a_port_in_use_is_one_line_naming_it():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(InputError, match=f"cannot listen on tcp/127.0.0.1:{port}: the port "
                                             f"is in use") as err:
            open_session(listen=[f"tcp/127.0.0.1:{port}"])
    assert err.value.field == "endpoints"
    assert ".rs:" not in str(err.value)
