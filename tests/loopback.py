"""Loopback addresses for the tests that start a server: a free TCP port on 127.0.0.1
and its zenoh endpoint."""

import socket


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that nothing listens on (at the time of asking)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    """Return the zenoh endpoint of ``port`` on the loopback interface."""
    return f"tcp/127.0.0.1:{port}"
