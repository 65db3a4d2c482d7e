"""Where the Franka driver's stroke forces come from.

Two sources, one interface (``read(robot_state) -> (3,) force, N, base frame``):

- :class:`ExternalWrenchEstimate`: libfranka's ``O_F_ext_hat_K``, the external
  wrench the robot estimates from its joint torque sensors, already in the
  base frame. No extra hardware, noisier than a sensor (a few newtons).
  **franky-sim reports it as zero always**, so in simulation this source gives
  no friction at all; the driver refuses such a stroke with a clear error.
- :class:`WrenchTopic`: a separate F/T sensor publishing
  ``geometry_msgs/msg/WrenchStamped`` as CDR on a zenoh key (what a ROS 2 F/T
  driver publishes through rmw_zenoh, or any zenoh publisher). The sensor is
  mounted on the flange: its force is rotated into the base frame with the
  end effector's orientation at the time of reading and the fixed
  ``ee_from_sensor`` rotation.

Neither the sign convention of a sensor (force on the finger or by it) nor its
weight matters downstream: the driver tares in free space and splits forces
into magnitudes (``robot_bridge.recordings.bag_trace.split_forces``).
"""

from __future__ import annotations

import abc
import threading
import time

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["WrenchSource", "ExternalWrenchEstimate", "WrenchTopic", "WRENCH_TYPE"]

WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"


class WrenchSource(abc.ABC):
    """A force reading in the base frame at the time of the call."""

    #: A name for messages (``"O_F_ext_hat_K"``, the topic key, ...).
    name = "wrench"

    @abc.abstractmethod
    def read(self, robot_state) -> np.ndarray:
        """Return the latest contact force (3,) N in the base frame."""

    def close(self) -> None:  # noqa: B027 (optional hook: most sources hold nothing)
        """Release what the source holds (nothing, unless a subclass says otherwise)."""


class ExternalWrenchEstimate(WrenchSource):
    """libfranka's estimated external wrench ``O_F_ext_hat_K`` (base frame)."""

    name = "O_F_ext_hat_K"

    def read(self, robot_state) -> np.ndarray:
        """Return the force part of ``robot_state.O_F_ext_hat_K``."""
        return np.asarray(robot_state.O_F_ext_hat_K, dtype=np.float64)[:3].copy()


class WrenchTopic(WrenchSource):
    """The latest ``WrenchStamped`` (CDR) published on a zenoh key.

    Parameters
    ----------
    key : str
        A zenoh key expression; wildcards allowed, so the rmw_zenoh key of a ROS
        topic matches with ``<domain>/<topic>/**``.
    session : zenoh.Session
        Subscribe on this (open) session; it stays the caller's.
    ee_from_sensor : (3, 3) array_like, optional
        Rotation of the sensor frame in the end-effector frame (identity: the
        sensor's axes are the flange's, z along the approach).
    max_age : float
        A reading older than this (s) is refused: the sensor stopped publishing.
    """

    def __init__(self, key: str, session, *, ee_from_sensor=None, max_age: float = 0.5):
        from rosbags.typesys import Stores, get_typestore

        self.name = key
        self.key = key
        self.max_age = float(max_age)
        self.ee_from_sensor = (np.eye(3) if ee_from_sensor is None
                               else np.asarray(ee_from_sensor, dtype=np.float64).reshape(3, 3))
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._lock = threading.Lock()
        self._latest: tuple[float, np.ndarray] | None = None
        self._bad = 0
        self._subscriber = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample) -> None:
        try:
            msg = self._typestore.deserialize_cdr(sample.payload.to_bytes(), WRENCH_TYPE)
            f = np.array([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z])
        except Exception:  # a foreign payload on the key: counted, never fatal
            with self._lock:
                self._bad += 1
            return
        with self._lock:
            self._latest = (time.monotonic(), f)

    def read(self, robot_state) -> np.ndarray:
        """Return the latest sensor force rotated into the base frame (EE orientation now)."""
        deadline = time.monotonic() + self.max_age
        while True:
            with self._lock:
                latest, bad = self._latest, self._bad
            now = time.monotonic()
            if latest is not None and now - latest[0] <= self.max_age:
                break
            if now >= deadline:  # waited max_age for a fresh one too
                extra = f" ({bad} payloads on it were not WrenchStamped CDR)" if bad else ""
                age = "none yet" if latest is None else f"the last {now - latest[0]:.2f} s ago"
                raise InputError(f"F/T topic {self.key!r}: no WrenchStamped within the last "
                                 f"{self.max_age:g} s ({age}){extra}", field="wrench_topic",
                                 code="missing")
            time.sleep(0.002)
        R = np.asarray(robot_state.O_T_EE.matrix, dtype=np.float64)[:3, :3]
        return R @ self.ee_from_sensor @ latest[1]

    def close(self) -> None:
        """Undeclare the subscriber."""
        try:
            self._subscriber.undeclare()
        except Exception:  # the session may be closed already
            pass
