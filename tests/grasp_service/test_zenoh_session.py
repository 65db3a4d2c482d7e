"""zenoh's session errors as one line a person can act on."""

import socket

from fgrasp_app.cli import main
from fgrasp_core.zenoh import session_error_message

IN_USE = ("Can not create a new TCP listener bound to tcp/127.0.0.1:7451: [127.0.0.1:7451: "
          "Address already in use (os error 98) at /root/.cargo/git/checkouts/zenoh-9c599d5ef3e"
          "0480e/cc83980/io/zenoh-link-commons/src/tcp.rs:61.] at /root/.cargo/git/checkouts/"
          "zenoh-9c599d5ef3e0480e/cc83980/io/zenoh-links/zenoh-link-tcp/src/unicast.rs:338.")
BAD_ENDPOINT = ('Json5Err(Message { msg: "Endpoints must be of the form <protocol>/<address>'
                '[?<metadata>][#<config>]: foo at /root/.cargo/git/x/endpoint.rs:615.", '
                'location: Some(Location { line: 1, column: 1 }) }) at '
                '/root/.cargo/x/config.rs:86.')


def test_port_in_use_names_the_endpoint_and_the_way_out():
    msg = session_error_message(RuntimeError(IN_USE), listen=["tcp/127.0.0.1:7451"])
    assert msg.startswith("cannot listen on tcp/127.0.0.1:7451: the port is in use")
    assert "--listen tcp/127.0.0.1:PORT" in msg
    assert ".rs" not in msg
    assert ".cargo" not in msg
    assert "\n" not in msg


def test_config_errors_keep_zenohs_sentence_only():
    msg = session_error_message(RuntimeError(BAD_ENDPOINT), listen=["foo"])
    assert msg == ("cannot open the zenoh session (listen foo): Endpoints must be of the form "
                   "<protocol>/<address>[?<metadata>][#<config>]: foo")
    assert session_error_message(RuntimeError("boom at /a/b.rs:1."), connect=["tcp/x:1"]) == \
        "cannot open the zenoh session (connect tcp/x:1): boom"


def test_serve_on_a_port_in_use_says_so_in_one_line_and_leaves_no_folder(tmp_path, capsys):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        data = tmp_path / "new" / "data"
        assert main(["serve", "--listen", f"tcp/127.0.0.1:{port}", "--data-dir", str(data),
                     "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err == (f"fgrasp serve: error: cannot listen on tcp/127.0.0.1:{port}: the port is "
                   f"in use (another fgrasp serve, driver or zenoh peer?); stop it, or listen "
                   f"elsewhere with --listen tcp/127.0.0.1:PORT\n")
    assert not (tmp_path / "new").exists()


def test_default_endpoint_follows_the_environment(monkeypatch):
    import json

    from fgrasp_core.zenoh import default_endpoint
    from grasp_service.client import client_config
    from grasp_service.service_config import ServiceConfig, replica_listen

    monkeypatch.delenv("FGRASP_ENDPOINT", raising=False)
    assert default_endpoint() == "tcp/127.0.0.1:7447"
    monkeypatch.setenv("FGRASP_ENDPOINT", " tcp/127.0.0.1:7501 ")
    assert default_endpoint() == "tcp/127.0.0.1:7501"
    assert json.loads(client_config().get_json("connect/endpoints")) == ["tcp/127.0.0.1:7501"]
    assert replica_listen(ServiceConfig()) == ["tcp/127.0.0.1:7501"]
    # an option still wins over the environment
    assert json.loads(client_config(["tcp/127.0.0.1:9"]).get_json("connect/endpoints")) == \
        ["tcp/127.0.0.1:9"]
    monkeypatch.setenv("FGRASP_ENDPOINT", "")
    assert default_endpoint() == "tcp/127.0.0.1:7447"
