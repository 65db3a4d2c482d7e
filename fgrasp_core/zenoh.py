"""The zenoh session of the service and its clients: the default endpoint, and
one-line messages for zenoh's errors when a session cannot open.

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

import os
import re

__all__ = ["session_error_message", "default_endpoint", "BUILTIN_ENDPOINT", "ENDPOINT_VARIABLE"]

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
    text = _RUST_LOCATION.sub("", str(exc)).strip()
    json5 = _JSON5_MESSAGE.search(text)
    if json5:
        text = json5.group("msg")
    text = _RUST_LOCATION.sub("", text).strip().rstrip(".")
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
