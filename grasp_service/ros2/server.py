"""The ROS 2 face of a grasp-service replica, spoken as rmw_zenoh speaks it.

:class:`Ros2Bridge` sits on a running :class:`~grasp_service.service.GraspService`
(its zenoh session and worker processes) and declares what an rmw_zenoh node
with one service server and one publisher would:

- a complete queryable on ``<domain>/<name>/moveit_msgs::srv::dds_::GraspPlanning_/
  RIHS01_<hash>``: each query's payload is the CDR request, its attachment
  (sequence number, timestamp, client GID); the reply, on the same key, carries
  the CDR response and an attachment echoing the sequence number and client GID
  with the server's timestamp;
- a publisher on ``<domain>/<name>/friction_map/sensor_msgs::msg::dds_::PointCloud2_/
  RIHS01_<hash>`` (transient local, depth 1), one sample per estimated friction map
  the service returns;
- liveliness tokens ``@ros2_lv/...`` for the node (NN), the service server (SS) and
  the publisher (MP): what ``ros2 node list``, ``ros2 service list`` and
  ``ros2 topic list`` read.

Planning runs in the service's worker processes (:mod:`.grasp_planning`); a
query is only taken and handed on here. Every query is answered exactly once:
a response with an error code for anything wrong in the CDR or the target, a
zenoh error reply (text) for a query that is not an rmw_zenoh request at all
(no or malformed attachment), since there is no client GID to answer to.
"""

from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor

from ..worker_pool import JobTimeout
from .graph import (
    MAP_QOS,
    SERVICE_QOS,
    data_key,
    decode_attachment,
    encode_attachment,
    gid_of,
    liveliness_token,
)
from .grasp_planning import SERVICE, Ros2Settings, answer_request, error_codes

__all__ = ["Ros2Bridge", "MAP_TYPE", "map_topic"]

log = logging.getLogger("grasp_service.ros2")

MAP_TYPE = "sensor_msgs/msg/PointCloud2"
_NODE_ID, _SERVICE_ID, _PUBLISHER_ID = 0, 1, 2


def map_topic(name: str) -> str:
    """Return the friction-map topic of service ``name``: ``<name>/friction_map``."""
    return name.rstrip("/") + "/friction_map"


class _Call:
    """One GraspPlanning query: answered exactly once, then finalised."""

    __slots__ = ("query", "attachment", "done", "lock", "t0")

    def __init__(self, query, attachment):
        self.query, self.attachment = query, attachment
        self.done, self.lock = False, threading.Lock()
        self.t0 = time.perf_counter()

    def reply(self, key: str, payload: bytes) -> bool:
        with self.lock:
            if self.done:
                return False
            self.done = True
        try:
            att = encode_attachment(self.attachment.sequence_number, self.attachment.gid)
            self.query.reply(key, payload, attachment=att)
            return True
        except Exception as exc:
            log.error("GraspPlanning: reply failed: %s", exc)
            return False
        finally:
            _finalise(self.query)


def _finalise(query) -> None:
    try:
        query.drop()
    except Exception:  # already finalised
        pass


class Ros2Bridge:
    """GraspPlanning server and friction-map publisher on a GraspService's session.

    ``Ros2Bridge(service, settings).start()`` after ``service.start()``;
    :meth:`stop` before ``service.stop()``.

    Attributes
    ----------
    service_key, map_key : str
        The zenoh key expressions of the service and of the friction-map topic.
    tokens : dict of str -> str
        Liveliness key expressions by entity kind (``NN``, ``SS``, ``MP``).
    """

    def __init__(self, service, settings: Ros2Settings | None = None):
        from .cdr import ros2_types
        from .typehash import type_hash_for

        self.service = service
        self.settings = settings or Ros2Settings()
        s = self.settings
        self.types = ros2_types(s.distro)
        self.codes = error_codes(s.distro)
        self.service_hash = type_hash_for(SERVICE, s.distro)
        self.map_hash = type_hash_for(MAP_TYPE, s.distro)
        self.service_key = data_key(s.domain, s.name, SERVICE, self.service_hash)
        self.map_name = map_topic(s.name)
        self.map_key = data_key(s.domain, self.map_name, MAP_TYPE, self.map_hash)
        self.tokens: dict[str, str] = {}
        self._declared: list = []
        self._publisher = None
        self._map_gid = b""
        self._map_seq = 0
        self._map_lock = threading.Lock()
        self._maps = ThreadPoolExecutor(1, thread_name_prefix="fgrasp-ros2-map")
        self._slots = threading.BoundedSemaphore(service.config.capacity)
        self._stopping = False
        self._pending: set[_Call] = set()
        self._count_lock = threading.Lock()
        self.served = 0
        self.failed = 0

    # -- lifecycle
    def start(self) -> Ros2Bridge:
        """Declare the queryable, the publisher and the liveliness tokens; return self."""
        from zenoh import CongestionControl, Reliability
        from zenoh.ext import CacheConfig, declare_advanced_publisher

        session = self.service.session
        if session is None:
            raise RuntimeError("start the GraspService before its ROS 2 bridge")
        s = self.settings
        zid = str(session.info.zid())
        common = dict(node=s.node, namespace="/", enclave="/")
        self.tokens = {
            "NN": liveliness_token(s.domain, zid, _NODE_ID, _NODE_ID, "NN", **common),
            "SS": liveliness_token(s.domain, zid, _NODE_ID, _SERVICE_ID, "SS", name=s.name,
                                   type_name=SERVICE, type_hash=self.service_hash,
                                   qos=SERVICE_QOS, **common),
            "MP": liveliness_token(s.domain, zid, _NODE_ID, _PUBLISHER_ID, "MP",
                                   name=self.map_name, type_name=MAP_TYPE,
                                   type_hash=self.map_hash, qos=MAP_QOS, **common),
        }
        self._map_gid = gid_of(self.tokens["MP"])
        # what rmw_zenoh declares for a reliable, transient-local, depth-1 publisher
        self._publisher = declare_advanced_publisher(
            session, self.map_key, reliability=Reliability.RELIABLE,
            congestion_control=CongestionControl.DROP,
            cache=CacheConfig(max_samples=MAP_QOS.depth), publisher_detection=True)
        self._declared.append(self._publisher)
        self._declared.append(session.declare_queryable(self.service_key, self._on_query,
                                                        complete=True))
        for key in self.tokens.values():
            self._declared.append(session.liveliness().declare_token(key))
        self.service.add_result_listener(self._on_result)
        log.info("ROS 2 (rmw_zenoh, %s, domain %d): service %s [%s], friction maps on %s",
                 s.distro, s.domain, s.name, SERVICE, self.map_name)
        return self

    def stop(self) -> None:
        """Answer what is pending, withdraw tokens, queryable and publisher (call it
        before the service closes its session)."""
        self._stopping = True
        for call in list(self._pending):
            self._answer(call, self._error_response(
                "FAILURE", "the service is shutting down; call again"), ok=False)
        for d in reversed(self._declared):
            try:
                d.undeclare()
            except Exception as exc:
                log.warning("ROS 2: undeclare failed: %s", exc)
        self._declared.clear()
        self._publisher = None
        self._maps.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Ros2Bridge:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the service
    def _error_response(self, code: str, message: str) -> bytes:
        from .grasp_planning import RESPONSE, _response

        return self.types.encode(_response(self.types, [], self.codes[code], message),
                                 RESPONSE)

    def _on_query(self, query) -> None:
        # zenoh's callback thread: check the attachment, take a slot, hand on, return
        from fgrasp_core.checks import InputError

        try:
            att = decode_attachment(None if query.attachment is None
                                    else query.attachment.to_bytes())
        except InputError as exc:
            with self._count_lock:
                self.failed += 1
            try:
                query.reply_err(f"{SERVICE}: {exc}")
            except Exception as send_exc:
                log.error("GraspPlanning: reply_err failed: %s", send_exc)
            _finalise(query)
            return
        call = _Call(query, att)
        try:
            if self._stopping:
                self._answer(call, self._error_response(
                    "FAILURE", "the service is shutting down; call again"), ok=False)
                return
            if not self._slots.acquire(blocking=False):
                self._answer(call, self._error_response(
                    "FAILURE", f"the service is busy ({self.service.config.capacity} "
                               f"GraspPlanning requests in flight); call again later"),
                    ok=False)
                return
            payload = b"" if query.payload is None else query.payload.to_bytes()
            self._pending.add(call)
            try:
                deadline = self.service.limits.default_deadline_s
                fut = self.service.submit_job(answer_request, payload, self.settings,
                                              self.service.data_dir, deadline=deadline)
            except BaseException:
                self._slots.release()
                self._pending.discard(call)
                raise
            fut.add_done_callback(lambda f: self._on_done(call, f, deadline))
        except Exception as exc:
            log.exception("GraspPlanning: intake failed")
            self._answer(call, self._error_response(
                "FAILURE", f"internal error: {type(exc).__name__}: {exc}"), ok=False)

    def _answer(self, call: _Call, payload: bytes, *, ok: bool) -> None:
        self._pending.discard(call)
        if call.reply(self.service_key, payload):
            with self._count_lock:
                if ok:
                    self.served += 1
                else:
                    self.failed += 1


    def _on_done(self, call: _Call, fut, deadline: float) -> None:
        try:
            if fut.cancelled():
                return
            exc = fut.exception()
            if isinstance(exc, JobTimeout):  # the pool killed the worker at the deadline
                self._answer(call, self._error_response(
                    "TIMED_OUT", f"planning did not finish within {deadline:.0f} s (the work "
                                 f"was stopped)"), ok=False)
                return
            if exc is not None:  # the worker died under the job, or could not run it
                log.error("GraspPlanning: worker failed: %s", exc)
                self._answer(call, self._error_response(
                    "FAILURE", f"the worker failed while planning ({type(exc).__name__}: "
                               f"{exc}); call again"), ok=False)
                return
            data, summary = fut.result()
            log.info("GraspPlanning: %s, %d grasps, %.3f s", summary["code"],
                     summary["n_grasps"], time.perf_counter() - call.t0)
            self._answer(call, data, ok=summary["code"] == "SUCCESS")
        except Exception as exc:
            log.exception("GraspPlanning: answer failed")
            self._answer(call, self._error_response(
                "FAILURE", f"internal error: {type(exc).__name__}: {exc}"), ok=False)
        finally:
            self._slots.release()

    # -- the friction map topic
    def _on_result(self, op: str, header: dict, data) -> None:
        if op == "estimate" and data and not self._stopping:
            try:
                self._maps.submit(self._publish_estimate, bytes(data))
            except RuntimeError:  # shut down meanwhile
                pass

    def _publish_estimate(self, ply: bytes) -> None:
        from friction_model.estimated_cloud import EstimatedCloud

        try:
            est = EstimatedCloud.from_ply(ply)
            self.publish_friction_map(est.cloud.xyz, est.mu, est.mu_var)
        except Exception:
            log.exception("ROS 2: cannot publish the friction map")

    def publish_friction_map(self, xyz, mu, mu_var, *, frame_id: str | None = None) -> int:
        """Publish one friction map (points in ``frame_id``, default the settings' frame)
        as PointCloud2; return its sequence number."""
        from .pointcloud2 import friction_cloud

        msg = friction_cloud(self.types, xyz, mu, mu_var,
                             frame_id=frame_id or self.settings.frame)
        payload = self.types.encode(msg, MAP_TYPE)
        with self._map_lock:
            if self._publisher is None:
                raise RuntimeError("the ROS 2 bridge is not started")
            self._map_seq += 1
            seq = self._map_seq
            self._publisher.put(payload, attachment=encode_attachment(seq, self._map_gid))
        return seq
