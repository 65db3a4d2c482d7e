"""GraspClient: the Python client of the grasp service, spreading work over replicas.

Replicas announce themselves with liveliness tokens ``<prefix>/replica/<id>``;
the client follows them (a liveliness subscriber with history), sends each
request to one live replica's own key ``<prefix>/replica/<id>/<op>`` in turn,
and fails over to the next one when a replica does not answer in time, is
shutting down, vanishes while a request is out, or is busy. With no replica
known it asks the shared key ``<prefix>/<op>``.
"""

from __future__ import annotations

import itertools
import json
import os
import threading
import time
import uuid
from dataclasses import dataclass

from fgrasp_core.checks import InputError
from fgrasp_core.zenoh import default_endpoint, zenoh_config

from .params import COMPARE, SAMPLER
from .schema import (
    PLAN_V2_FIELDS,
    PLAN_VERSION,
    VERSION,
    ErrorCode,
    ServiceError,
    dumps,
    encoding_for,
)
from .store import check_object_id

__all__ = ["GraspClient", "BlobReply", "client_config"]

# A replica that failed to answer is skipped for this long (s) while others are live.
_SUSPECT_S = 5.0


class _Waiter:
    """One request out to a replica: cancelled when the replica's token goes."""

    __slots__ = ("token", "lost")

    def __init__(self, token):
        self.token = token
        self.lost = False


@dataclass(frozen=True)
class BlobReply:
    """A reply that carries bulk data.

    Attributes
    ----------
    data : bytes
        The PLY file (estimated cloud, friction mesh).
    header : dict
        The JSON document (estimate-reply, mesh-reply, object-info).
    """

    data: bytes
    header: dict

    @property
    def replica(self) -> str | None:
        return self.header.get("replica")


def client_config(connect=None, config: str | None = None):
    """Return the zenoh config of a client session: the file ``config`` unchanged (with
    ``connect`` endpoints when given), else a peer that listens nowhere, with multicast
    scouting off, connected to ``connect`` (default: :func:`default_endpoint`,
    ``$FGRASP_ENDPOINT`` or ``tcp/127.0.0.1:7447``)."""
    if config:
        return zenoh_config(config, connect=connect)
    return zenoh_config(listen=[], connect=list(connect) if connect else [default_endpoint()])


def _read_source(src, what: str) -> bytes:
    if isinstance(src, bytes | bytearray | memoryview):
        return bytes(src)
    if hasattr(src, "to_ply"):
        return src.to_ply()
    if isinstance(src, str | os.PathLike):
        try:
            with open(src, "rb") as fh:
                return fh.read()
        except OSError as exc:
            raise InputError(f"{what} {src}: cannot read ({exc.strerror})", field=what,
                             code="missing") from None
    raise InputError(f"{what}: expected PLY bytes, a path or an object with to_ply(), got "
                     f"{type(src).__name__}", field=what, code="format")


def _convert(reply):
    """Return a plain tuple of a zenoh Reply (zenoh objects are not kept past the callback)."""
    ok = reply.ok
    if ok is not None:
        att = ok.attachment
        return ("ok", str(ok.key_expr), ok.payload.to_bytes(),
                None if att is None else att.to_bytes(), str(ok.encoding))
    return ("err", reply.err.payload.to_bytes())


class GraspClient:
    """Client of the fgrasp/1 service.

    Parameters
    ----------
    prefix : str
        Key prefix the replicas serve (``fgrasp serve --prefix``).
    connect : list of str, optional
        Zenoh endpoints (default ``$FGRASP_ENDPOINT``, else ``tcp/127.0.0.1:7447``).
    config : str, optional
        Path of a zenoh JSON5 config for the client session.
    timeout : float
        Seconds one attempt may take; also sent as the request's deadline.
    discover_timeout : float
        Seconds :meth:`__init__` waits for a first replica token.

    Raises
    ------
    ServiceError
        From every request method: the service's error (code, message, field),
        or ``unavailable`` when no replica answered.
    """

    def __init__(self, prefix: str = "fgrasp/default", connect=None, config: str | None = None,
                 timeout: float = 30.0, *, discover_timeout: float = 2.0):
        import zenoh

        if not (isinstance(timeout, int | float) and timeout > 0):
            raise InputError(f"timeout: must be > 0 s, got {timeout!r}", field="timeout",
                             code="range")
        self.prefix = prefix.strip("/")
        self.timeout = float(timeout)
        self._zenoh = zenoh
        self._lock = threading.Lock()
        self._live: dict[str, float] = {}
        self._suspect: dict[str, float] = {}
        self._waiters: dict[str, set] = {}
        self._rr = itertools.count()
        self._found = threading.Event()
        self._session = zenoh.open(client_config(connect, config))
        try:
            self._sub = self._session.liveliness().declare_subscriber(
                f"{self.prefix}/replica/*", self._on_token, history=True)
            self._found.wait(discover_timeout)
        except BaseException:
            self._session.close()
            raise

    # -- replicas
    def _on_token(self, sample) -> None:
        rid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == self._zenoh.SampleKind.PUT:
                self._live[rid] = time.monotonic()
                self._suspect.pop(rid, None)
                self._found.set()
                return
            self._live.pop(rid, None)
            waiters = list(self._waiters.get(rid, ()))
        for w in waiters:
            w.lost = True
            w.token.cancel()

    def replicas(self) -> list[str]:
        """Return the ids of the replicas whose liveliness tokens are alive."""
        with self._lock:
            return sorted(self._live)

    def settle(self, quiet: float = 0.3, timeout: float = 3.0) -> list[str]:
        """Wait until no new replica token has arrived for ``quiet`` seconds (at most
        ``timeout``); return the live replicas.

        A new client hears the replicas' tokens one by one; call this before
        :meth:`put_object` or :meth:`delete_object` from a short-lived client
        (a command line) so that they reach every replica, not only the first.
        """
        deadline = time.monotonic() + timeout
        seen, since = self.replicas(), time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            now = self.replicas()
            if now != seen:
                seen, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                break
        return seen

    def _candidates(self) -> list[str | None]:
        now = time.monotonic()
        with self._lock:
            live = sorted(self._live)
            good = [r for r in live if self._suspect.get(r, 0.0) <= now]
            rest = [r for r in live if r not in good]
            start = next(self._rr)
        if good:
            k = start % len(good)
            good = good[k:] + good[:k]
        return good + rest if (good or rest) else [None]

    def _mark_suspect(self, rid: str | None) -> None:
        if rid is not None:
            with self._lock:
                self._suspect[rid] = time.monotonic() + _SUSPECT_S

    # -- transport
    def _key(self, rid: str | None, path: str) -> str:
        return f"{self.prefix}/{path}" if rid is None else f"{self.prefix}/replica/{rid}/{path}"

    def _get_once(self, key: str, rid: str | None, payload: bytes, attachment: bytes | None,
                  encoding: str, timeout: float):
        """Return ("ok", [replies]) | ("err", ServiceError) | ("lost", reason)."""
        waiter = _Waiter(self._zenoh.CancellationToken())
        if rid is not None:
            with self._lock:
                self._waiters.setdefault(rid, set()).add(waiter)
                alive = rid in self._live
            if not alive:
                self._drop_waiter(rid, waiter)
                return ("lost", f"replica {rid} is gone")
        try:
            # a channel, not a Python callback: a callback handler costs a thread per get
            handler = self._session.get(key, payload=payload, attachment=attachment,
                                        encoding=encoding, timeout=timeout,
                                        cancellation_token=waiter.token)
            items = [_convert(r) for r in handler]
        except self._zenoh.ZError:
            # zenoh raises "Query was cancelled" from the channel when the replica's token
            # goes mid-answer and this client cancels the get: a lost replica, not an error
            if not waiter.lost:
                raise
            items = []
        finally:
            if rid is not None:
                self._drop_waiter(rid, waiter)
        if waiter.lost:
            return ("lost", f"replica {rid} went away while answering")
        replies = [i for i in items if i[0] == "ok"]
        errs = [i for i in items if i[0] == "err"]
        if replies:
            return ("ok", replies)
        for e in errs:
            exc = ServiceError.from_payload(e[1])
            if exc is not None:
                return ("err", exc)
        text = errs[0][1].decode("utf-8", "replace") if errs else "no queryable answered"
        return ("lost", f"{rid or key}: {text}")

    def _drop_waiter(self, rid: str, waiter) -> None:
        with self._lock:
            s = self._waiters.get(rid)
            if s is not None:
                s.discard(waiter)

    def _request(self, op: str, path: str, header: dict | None, blob: bytes | None = None, *,
                 replica: str | None = None, retry_not_found: bool = False,
                 timeout: float | None = None):
        """Send one request; fail over between replicas; return (replies, replica)."""
        timeout = self.timeout if timeout is None else float(timeout)
        if header is not None:
            header = {"version": VERSION, "request_id": uuid.uuid4().hex,
                      "deadline_ms": max(1, int(timeout * 1000)), **header}
            header = {"version": header.pop("version"), **header}
        if blob is None:
            payload, attachment = (dumps(header) if header else b""), None
            encoding = encoding_for(f"{op}-request")
        else:
            payload, attachment = blob, dumps(header or {"version": VERSION})
            encoding = encoding_for(f"{op}-request", "application/x-ply")
        problems: list[str] = []
        busy = not_found = None
        # busy is transient: retry (backing off) until the timeout is spent; a round in
        # which every replica was lost is tried once more, then it is an error
        end = time.monotonic() + timeout
        lost_rounds = 0
        for attempt in itertools.count():
            busy = None
            lost_only = True
            cands = [replica] if replica is not None else self._candidates()
            for rid in cands:
                kind, value = self._get_once(self._key(rid, path), rid, payload, attachment,
                                             encoding, timeout + 0.5)
                if kind == "ok":
                    return value, rid
                if kind == "lost":
                    self._mark_suspect(rid)
                    problems.append(value)
                    continue
                exc = value
                if exc.code == ErrorCode.UNAVAILABLE:  # shutting down: as good as lost
                    self._mark_suspect(rid)
                    problems.append(exc.message)
                    continue
                lost_only = False
                if exc.code == ErrorCode.BUSY:
                    busy = exc
                    continue
                if exc.code == ErrorCode.NOT_FOUND and retry_not_found and replica is None:
                    not_found = exc
                    continue
                raise exc
            if busy is None:
                if not_found is not None:
                    raise not_found
                lost_rounds += 1 if lost_only else 0
                if lost_rounds >= 2 or replica is not None:
                    break
            pause = min(0.05 * 2 ** attempt, 0.5)
            if time.monotonic() + pause > end:
                break
            time.sleep(pause)
        if busy is not None:
            raise busy
        if not_found is not None:
            raise not_found
        raise ServiceError(ErrorCode.UNAVAILABLE, f"no replica of {self.prefix!r} answered "
                           f"{op}: " + "; ".join(problems[-4:]))

    @staticmethod
    def _json(replies) -> dict:
        return json.loads(replies[0][2])

    @staticmethod
    def _blob(replies) -> BlobReply:
        r = replies[0]
        return BlobReply(r[2], json.loads(r[3]) if r[3] else {})

    # -- the API
    def health(self, replica: str | None = None) -> dict:
        """Return the health document of one replica (the next one, or ``replica``)."""
        replies, _ = self._request("health", "health", {}, replica=replica)
        return self._json(replies)

    def _object_args(self, mesh, object_id) -> tuple[dict, bytes | None]:
        if (mesh is None) == (object_id is None):
            raise InputError("give either a mesh or an object_id", field="object_id",
                             code="missing")
        if object_id is not None:
            return {"object_id": check_object_id(object_id)}, None
        return {}, _read_source(mesh, "mesh")

    def plan(self, mesh=None, *, object_id: str | None = None, friction: str = "estimated",
             n_samples: int = SAMPLER.n_samples, top_k: int = SAMPLER.top_k, seed: int = 0,
             replica: str | None = None, **params) -> dict:
        """Return the plan-reply document: ``grasps`` (Grasp JSON forms, best first),
        ``rejections``, ``timing``, ``friction_mode``, ``replica``.

        Parameters
        ----------
        mesh : FrictionMesh, PLY bytes or path, optional
            Sent inline; or give ``object_id`` of a stored object.
        params
            ``n_approaches``, ``num_edges``, ``contact_radius``, ``support_z``,
            ``default_mu`` (friction for a PLY without face mu), ``max_tilt``; and
            the ``fgrasp/2`` fields ``rank`` (``quality``, ``hold``, ``p_hold``),
            ``object_mass`` (kg), ``density`` (kg/m^3), ``grip_force`` (N). The
            request is sent as ``fgrasp/2`` when one of those is given, else as
            ``fgrasp/1`` (which a service of either version answers).
        """
        head, blob = self._object_args(mesh, object_id)
        head.update(friction=str(friction), n_samples=int(n_samples), top_k=int(top_k),
                    seed=int(seed), **params)
        if any(k in params for k in PLAN_V2_FIELDS):
            head["version"] = PLAN_VERSION
        replies, _ = self._request("plan", "plan", head, blob, replica=replica,
                                   retry_not_found=object_id is not None)
        return self._json(replies)

    def hold(self, grasps, mesh=None, *, object_id: str | None = None,
             replica: str | None = None, **params) -> dict:
        """Return the hold-reply document: the grasps with ``hold`` and ``p_hold``,
        ``object_mass`` (the mass and centre of mass used) and ``hold_summary``.

        Parameters
        ----------
        grasps : sequence of Grasp or of their JSON forms
        mesh : FrictionMesh, PLY bytes or path, optional
            Sent inline; or give ``object_id`` of a stored object.
        params
            ``friction`` (default each grasp's own mode), ``object_mass`` (kg),
            ``density`` (kg/m^3), ``grip_force`` (N), ``support_z`` (m),
            ``default_mu``.
        """
        head, blob = self._object_args(mesh, object_id)
        head.update(version=PLAN_VERSION, **params,
                    grasps=[g.to_dict() if hasattr(g, "to_dict") else g for g in grasps])
        replies, _ = self._request("hold", "hold", head, blob, replica=replica,
                                   retry_not_found=object_id is not None)
        return self._json(replies)

    def compare(self, mesh=None, *, object_id: str | None = None, uniform_mu: float,
                lcb_k: float = COMPARE.lcb_k, n_samples: int = SAMPLER.n_samples,
                top_k: int = SAMPLER.top_k, seed: int = 0,
                replica: str | None = None, **params) -> dict:
        """Return the compare-reply document (see :func:`grasp_service.compare.compare_modes`)."""
        head, blob = self._object_args(mesh, object_id)
        head.update(uniform_mu=float(uniform_mu), lcb_k=float(lcb_k), n_samples=int(n_samples),
                    top_k=int(top_k), seed=int(seed), **params)
        replies, _ = self._request("compare", "compare", head, blob, replica=replica,
                                   retry_not_found=object_id is not None)
        return self._json(replies)

    def estimate(self, cloud, trace, *, n_materials: int | None = None, seed: int = 0,
                 replica: str | None = None, **params) -> BlobReply:
        """Return the estimated cloud (``data``: PLY with mu, mu_var ...) and its
        ``header["summary"]``.

        Parameters
        ----------
        cloud : PointCloud, PLY bytes or path
        trace : HapticTrace or its JSON dict
        params
            Further keywords of ``friction_model.estimate_friction``.
        """
        tdict = trace.to_dict() if hasattr(trace, "to_dict") else trace
        head = {"trace": tdict, "n_materials": n_materials, "seed": int(seed)}
        if params:
            head["params"] = params
        replies, _ = self._request("estimate", "estimate", head, _read_source(cloud, "cloud"),
                                   replica=replica)
        return self._blob(replies)

    def mesh(self, cloud, *, store_as: str | None = None, replica: str | None = None,
             **params) -> BlobReply:
        """Return the FrictionMesh PLY (``data``) reconstructed from an estimated cloud.

        ``params`` are keywords of :func:`meshing.reconstruct` (``method``,
        ``depth``, ``feature_size``, ``max_faces``, ``density_quantile``,
        ``max_gap``, ``default_mu``, ``seed``); omitted ones take its defaults (a
        depth sized to the object, decimated). ``store_as`` also stores the mesh
        as ``objects/<id>`` on the replica that meshed it.
        """
        head = dict(params)
        if store_as is not None:
            head["store_as"] = check_object_id(store_as, "store_as")
        replies, _ = self._request("mesh", "mesh", head, _read_source(cloud, "cloud"),
                                   replica=replica)
        return self._blob(replies)

    def grasp(self, cloud, trace, *, friction: str = "lcb:2",
              n_samples: int = SAMPLER.n_samples, top_k: int = SAMPLER.top_k, seed: int = 0,
              n_materials: int | None = None,
              return_mesh: bool = False, store_as: str | None = None,
              estimate_params: dict | None = None, replica: str | None = None,
              **params) -> BlobReply:
        """Return grasps for the object in a scene cloud after one stroke, in one request.

        The service estimates, meshes and plans (:func:`grasp_service.grasp_from_cloud`).
        ``header`` is the grasp-reply document (``grasps`` best first, ``rejections``,
        ``materials``, ``mesh``, ``timing`` and ``stage_timing`` in s); ``data`` is the
        friction mesh PLY with ``return_mesh``, else empty.

        Parameters
        ----------
        cloud : PointCloud, PLY bytes or path
        trace : HapticTrace or its JSON dict
        estimate_params : dict, optional
            Further keywords of ``friction_model.estimate_friction``.
        params
            Meshing (``method``, ``depth``, ``feature_size``, ``max_faces``,
            ``density_quantile``, ``max_gap``) and planning (``n_approaches``,
            ``num_edges``, ``contact_radius``, ``support_z``, ``max_tilt``) keywords;
            and the ``fgrasp/2`` fields of :meth:`plan` (``rank``, ``object_mass``,
            ``density``, ``grip_force``, ``torsion_radius``, ``patch_radius``), which
            send the request as ``fgrasp/2``.
        """
        tdict = trace.to_dict() if hasattr(trace, "to_dict") else trace
        head = {"trace": tdict, "n_materials": n_materials, "seed": int(seed),
                "friction": str(friction), "n_samples": int(n_samples), "top_k": int(top_k),
                **params}
        if any(k in params for k in PLAN_V2_FIELDS):
            head["version"] = PLAN_VERSION
        if return_mesh:
            head["return_mesh"] = True
        if estimate_params:
            head["params"] = dict(estimate_params)
        if store_as is not None:
            head["store_as"] = check_object_id(store_as, "store_as")
        replies, _ = self._request("grasp", "grasp", head, _read_source(cloud, "cloud"),
                                   replica=replica)
        r = replies[0]
        if r[3]:                                   # the mesh PLY, the JSON as attachment
            return BlobReply(r[2], json.loads(r[3]))
        return BlobReply(b"", json.loads(r[2]))

    def next_stroke(self, estimated, *, touched_xyz=None, strokes=None, focus_xyz=None,
                    refused=None, seed: int = 0, replica: str | None = None,
                    **params) -> dict:
        """Return the next stroke to make (the next_stroke-reply document: ``start``,
        ``end`` in m, ``score``, expected SD reduction ...).

        Parameters
        ----------
        estimated : EstimatedCloud, PLY bytes or path
            The current estimate (``fgrasp estimate`` output).
        touched_xyz : (k, 3) float, optional
            Contact points of the strokes so far.
        strokes : (k, 2, 3) float, optional
            Start and end of the strokes so far (turns the next one away from
            them while no edge within one colour is known).
        focus_xyz : (j, 3) float, optional
            Points the stroke should pass near (e.g. the best grasps' contacts).
        refused : list of (ends (2, 3), up (3,) or None), optional
            Strokes the robot could not make and the outward normal of the face each
            was on (None: any face); each face's proposals keep off their ends, as in
            :func:`friction_model.stroke_planning.plan_stroke`.
        params
            ``length`` (min, max), ``n_candidates``, ``reach``, ``finger_radius``.
        """
        import numpy as np

        head: dict = {"seed": int(seed), **params}
        if "length" in head:
            head["length"] = [float(v) for v in head["length"]]
        if "reach" in head and head["reach"] is not None:
            head["reach"] = np.asarray(head["reach"], dtype=float).tolist()
        for key, pts in (("touched_xyz", touched_xyz), ("focus_xyz", focus_xyz)):
            if pts is not None:
                head[key] = np.asarray(pts, dtype=float).reshape(-1, 3).tolist()
        if strokes is not None:
            head["strokes"] = np.asarray(strokes, dtype=float).reshape(-1, 2, 3).tolist()
        if refused is not None:
            from fgrasp_core.checks import check_array

            head["refused"] = [
                {"ends": check_array(ends, f"refused[{i}].ends", (2, 3)).tolist(),
                 "up": None if up is None else check_array(up, f"refused[{i}].up", (3,)).tolist()}
                for i, (ends, up) in enumerate(refused)]
        replies, _ = self._request("next_stroke", "next_stroke", head,
                                   _read_source(estimated, "estimated"), replica=replica)
        return self._json(replies)

    def objects(self, replica: str | None = None) -> list[dict]:
        """Return the infos (``id``, ``n_faces``, ``bytes``, ``mtime``) of stored objects."""
        replies, _ = self._request("objects", "objects", {}, replica=replica)
        return self._json(replies)["objects"]

    def put_object(self, object_id: str, mesh, *, default_mu: float | None = None,
                   replica: str | None = None) -> dict:
        """Store ``mesh`` (FrictionMesh, PLY bytes or path) as ``object_id``.

        Without ``replica`` it goes to every live replica (each keeps its own
        data directory); returns the object-info of the first plus
        ``stored_on`` (replica ids).
        """
        oid = check_object_id(object_id)
        blob = _read_source(mesh, "mesh")
        head = {"op": "put"} if default_mu is None else {"op": "put", "default_mu": default_mu}
        targets = [replica] if replica is not None else (self.replicas() or [None])
        info, stored, last = None, [], None
        for rid in targets:
            try:
                replies, used = self._request("objects", f"objects/{oid}", head, blob,
                                              replica=rid)
            except ServiceError as exc:
                if exc.code in (ErrorCode.BUSY, ErrorCode.UNAVAILABLE) and len(targets) > 1:
                    last = exc
                    continue
                raise
            doc = self._json(replies)
            info = info or doc
            stored.append(doc.get("replica", used))
        if info is None:
            raise last
        return {**info, "stored_on": stored}

    def get_object_bytes(self, object_id: str, replica: str | None = None) -> BlobReply:
        """Return the stored PLY bytes (``data``) and object-info (``header``)."""
        oid = check_object_id(object_id)
        replies, _ = self._request("objects", f"objects/{oid}", {"op": "get"}, replica=replica,
                                   retry_not_found=True)
        return self._blob(replies)

    def get_object(self, object_id: str, replica: str | None = None):
        """Return the stored FrictionMesh."""
        from meshing.friction_mesh import FrictionMesh

        return FrictionMesh.from_ply(self.get_object_bytes(object_id, replica).data)

    def delete_object(self, object_id: str, replica: str | None = None) -> list[str]:
        """Delete ``object_id`` from every live replica (or ``replica``); return where it was."""
        oid = check_object_id(object_id)
        targets = [replica] if replica is not None else (self.replicas() or [None])
        deleted, last = [], None
        for rid in targets:
            try:
                replies, used = self._request("objects", f"objects/{oid}", {"op": "delete"},
                                              replica=rid)
                deleted.append(self._json(replies).get("replica", used))
            except ServiceError as exc:
                if exc.code != ErrorCode.NOT_FOUND:
                    raise
                last = exc
        if not deleted and last is not None:
            raise last
        return deleted

    # -- lifecycle
    def close(self) -> None:
        """Close the zenoh session (idempotent)."""
        if self._session is not None:
            try:
                self._sub.undeclare()
            except Exception:
                pass
            self._session.close()
            self._session = None

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
