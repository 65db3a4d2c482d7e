"""Every zenoh session of the project is configured here: the default endpoint,
endpoint checks, one config builder, opening a session, and one-line messages for
zenoh's errors when a session cannot open. The service, its clients, the robot
drivers and their clients all build their sessions with :func:`zenoh_config` /
:func:`open_session`, so an endpoint or a config file is checked the same way
everywhere.

Without ``--listen`` / ``--connect``, ``fgrasp serve`` listens on, and every
client (``--remote`` commands, :class:`grasp_service.GraspClient`) connects to,
:func:`default_endpoint`: ``$FGRASP_ENDPOINT`` when set, else
``tcp/127.0.0.1:7447``. So one ``export FGRASP_ENDPOINT=tcp/127.0.0.1:7500``
moves a whole session of commands to another port.

zenoh's exceptions carry the Rust source path of every layer they passed
(``... at /root/.cargo/git/checkouts/zenoh-.../tcp.rs:61.``) and, for a bad
config, a debug dump of the JSON5 error. A person needs the cause and what to
do: :func:`session_error_message` gives that.
"""

from __future__ import annotations

import json
import os
import re

from .errors import InputError, clip

__all__ = ["session_error_message", "default_endpoint", "BUILTIN_ENDPOINT", "ENDPOINT_VARIABLE",
           "check_endpoints", "zenoh_config", "open_session"]

#: The service's endpoint when neither an option nor the environment names one.
BUILTIN_ENDPOINT = "tcp/127.0.0.1:7447"
#: The environment variable that replaces :data:`BUILTIN_ENDPOINT`.
ENDPOINT_VARIABLE = "FGRASP_ENDPOINT"


def default_endpoint() -> str:
    """Return the endpoint the service listens on and clients connect to by default:
    ``$FGRASP_ENDPOINT`` when set and not empty, else ``tcp/127.0.0.1:7447``."""
    return os.environ.get(ENDPOINT_VARIABLE, "").strip() or BUILTIN_ENDPOINT

_RUST_LOCATION = re.compile(r"\s+at\s+\S+\.rs:\d+\.?")
_JSON5_MESSAGE = re.compile(r'msg:\s*"(?P<msg>[^"]*)"')
_BOUND_TO = re.compile(r"bound to (?P<endpoint>[a-z0-9]+/\S+?):\s")


def _cause(exc: BaseException) -> str:
    """Return zenoh's error text without Rust source paths or a JSON5 error's dump."""
    text = _RUST_LOCATION.sub("", str(exc)).strip()
    json5 = _JSON5_MESSAGE.search(text)
    if json5:
        text = json5.group("msg")
    return _RUST_LOCATION.sub("", text).strip().rstrip(".")


def session_error_message(exc: BaseException, *, listen=None, connect=None,
                          listen_flag: str = "--listen") -> str:
    """Return one line saying why a zenoh session did not open and what to do.

    Parameters
    ----------
    exc : Exception
        What ``zenoh.open`` (or building its config) raised.
    listen, connect : list of str, optional
        The endpoints asked for, named in the message.
    listen_flag : str
        The option that sets the listen endpoint, for the advice.
    """
    text = _cause(exc)
    if "Address already in use" in text:
        m = _BOUND_TO.search(text)
        endpoint = m.group("endpoint") if m else ", ".join(listen or []) or "the endpoint"
        return (f"cannot listen on {endpoint}: the port is in use (another fgrasp serve, "
                f"driver or zenoh peer?); stop it, or listen elsewhere with {listen_flag} "
                f"tcp/127.0.0.1:PORT")
    asked = "; ".join(f"{what} {', '.join(eps)}" for what, eps in (("listen", listen or []),
                                                                  ("connect", connect or []))
                      if eps)
    return f"cannot open the zenoh session ({asked}): {text}" if asked else \
        f"cannot open the zenoh session: {text}"


_ENDPOINT_RE = re.compile(r"(?P<proto>[a-z][a-z0-9\-]*)/(?P<addr>[^#?]+)(?P<rest>[#?].*)?")
_PORTED = ("tcp", "udp", "tls", "quic", "ws")


def check_endpoints(endpoints, field: str) -> list[str]:
    """Return ``endpoints`` as a list if each reads ``<proto>/<address>`` (with a
    port for tcp, udp, tls, quic, ws), e.g. ``tcp/127.0.0.1:7448``.

    zenoh checks a listen endpoint when the session opens but a connect
    endpoint only when it dials, so a typo would otherwise look like a
    missing peer.

    Raises
    ------
    InputError
        ``field`` is one string instead of a list, or an entry is not an endpoint.
    """
    if isinstance(endpoints, str):
        raise InputError(f"{field}: expected a list of endpoints, got one string "
                         f"{endpoints!r}", field=field, code="format")
    out = []
    for e in endpoints:
        m = _ENDPOINT_RE.fullmatch(e) if isinstance(e, str) else None
        port = m.group("addr").rpartition(":")[2] if m else ""
        if m is None or (m.group("proto") in _PORTED and not (
                port.isdigit() and 0 < int(port) < 65536)):
            raise InputError(f"{field}: {e!r} is not a zenoh endpoint like "
                             f"'tcp/127.0.0.1:7448'", field=field, code="format")
        out.append(e)
    return out


def zenoh_config(config=None, *, mode: str | None = None, listen=None, connect=None):
    """Return a ``zenoh.Config``.

    Parameters
    ----------
    config : str, path, dict or None
        None: the embedded default, a peer with multicast scouting off (so nothing
        is reached that was not named). A dict or JSON5 text (starting with ``{``):
        that config. Otherwise the path of a JSON5 file, whose size, encoding and
        nesting are checked before zenoh's parser sees it.
    mode : str, optional
        ``"peer"`` or ``"client"``; replaces the config's mode.
    listen, connect : sequence of str, optional
        Endpoints such as ``tcp/127.0.0.1:7448``; when given (even empty) they
        replace the config's.

    Raises
    ------
    InputError
        A bad endpoint (field ``listen`` / ``connect``), or a config zenoh cannot
        load (field ``config``).
    """
    import zenoh

    listen = None if listen is None else check_endpoints(listen, "listen")
    connect = None if connect is None else check_endpoints(connect, "connect")
    if config is None:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(mode or "peer"))
        conf.insert_json5("scouting/multicast/enabled", "false")
    else:
        text = json.dumps(config) if isinstance(config, dict) else str(config)
        inline = isinstance(config, dict) or text.lstrip().startswith("{")
        try:
            if inline:
                conf = zenoh.Config.from_json5(text)
            else:
                from .jsonio import check_json5_file

                check_json5_file(text, "config")  # bounded before zenoh's parser
                conf = zenoh.Config.from_file(text)
        except (KeyboardInterrupt, SystemExit, InputError):
            raise
        except BaseException as exc:  # zenoh's ZError, or a Rust panic (a BaseException)
            where = "the inline config" if inline else text
            raise InputError(f"config {clip(where, 300)}: cannot load zenoh config "
                             f"({clip(_cause(exc), 300)})", field="config",
                             code="format") from None
        if mode:
            conf.insert_json5("mode", json.dumps(mode))
    if listen is not None:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    if connect is not None:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    return conf


def open_session(config=None, *, mode: str | None = None, listen=None, connect=None,
                 listen_flag: str = "--listen"):
    """Return an open zenoh session (arguments as :func:`zenoh_config`); close it when done.

    Raises
    ------
    InputError
        zenoh refused the session (bad address, port in use): one line naming the
        endpoints and what to do (field ``endpoints``).
    """
    import zenoh

    conf = zenoh_config(config, mode=mode, listen=listen, connect=connect)
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise InputError(session_error_message(exc, listen=listen, connect=connect,
                                               listen_flag=listen_flag),
                         field="endpoints", code="invalid") from None
