"""Where a robot driver listens and the key prefix it serves by default.

Standard library only: ``fgrasp explore/trial --help`` shows these without loading the
wire protocol (:mod:`robot_bridge.wire` re-exports both).
"""

__all__ = ["DEFAULT_PREFIX", "DEFAULT_DRIVER_ENDPOINT"]

#: Key prefix of a driver's operations, ``<prefix>/<op>``.
DEFAULT_PREFIX = "fgrasp/default"
#: Where a driver listens by default (the grasp service takes 7447).
DEFAULT_DRIVER_ENDPOINT = "tcp/127.0.0.1:7448"
