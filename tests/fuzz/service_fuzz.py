"""Fuzz the running service: mutated requests over zenoh to a replica on a loopback port.

Each input is one query: a key under the prefix, a JSON document and an
optional PLY blob (with a blob, the blob is the payload and the JSON the
attachment), mutated in the document, the blob or the key. The replica runs
with 4 s deadlines, so every query must be answered within the hang bound,
exactly once, and never ``internal``: outcomes ``valid`` (an ok reply),
``input_error`` (an error reply with any other code, ``timeout`` included),
``crash`` (``internal``, or not exactly one reply), ``hang`` (no reply in time).
"""

from __future__ import annotations

import base64
import contextlib
import json
import tempfile
import time
import uuid

import numpy as np

from tests.fuzz.mutate import mutate
from tests.fuzz.runner import HANG_S, Counts
from tests.fuzz.targets import REQUEST_TARGET, tiny_cloud, tiny_mesh
from tests.loopback import free_port

__all__ = ["running_replica", "request_seeds", "request_inputs", "send", "fuzz_service",
           "pack", "unpack"]

_HOSTILE_KEYS = ["objects/*", "objects/**", "objects/a?b", "objects/a?b=c", "objects/" + "x" * 70,
                 "plan?x=1", "objects/fuzzobj?op=delete", "objects/-bad", "objects/a.b",
                 "objects/fuzzobj/extra", "objects/$*"]


@contextlib.contextmanager
def running_replica(workers: int = 2):
    """Yield ``(session, prefix, service)``: a replica with 4 s deadlines and a client
    session, and the object ``fuzzobj`` stored; everything is stopped after."""
    import zenoh

    from grasp_service.client import GraspClient, client_config
    from grasp_service.schema import Limits
    from grasp_service.service import GraspService
    from grasp_service.service_config import ServiceConfig

    prefix = f"fuzz/{uuid.uuid4().hex[:8]}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    limits = Limits(max_request_bytes=8 << 20, default_deadline_s=4.0, max_deadline_s=4.0)
    with tempfile.TemporaryDirectory(prefix="fgrasp-fuzz-svc-") as data_dir:
        service = GraspService(ServiceConfig(prefix=prefix, listen=(endpoint,), workers=workers,
                                             data_dir=data_dir, limits=limits,
                                             threads_per_worker=1)).start()
        try:
            with GraspClient(prefix=prefix, connect=[endpoint], timeout=30) as c:
                c.put_object("fuzzobj", tiny_mesh())
            session = zenoh.open(client_config([endpoint]))
            time.sleep(0.3)
            try:
                yield session, prefix, service
            finally:
                session.close()
        finally:
            service.stop()


def _doc(**kw) -> bytes:
    return json.dumps({"version": "fgrasp/1", **kw}).encode()


def request_seeds() -> list[tuple[str, bytes, bytes | None]]:
    """Return valid ``(key suffix, json document, blob or None)`` requests of every op."""
    mesh, est = tiny_mesh().to_ply(), tiny_cloud()
    cloud = est.cloud.to_ply()
    t = np.linspace(0, 1, 12)
    trace = {"contact_xyz": np.column_stack([np.linspace(0.485, 0.515, 12), np.zeros(12),
                                             np.full(12, 0.06)]).tolist(),
             "f_tangential": (1.5 + t).tolist(), "f_normal": [5.0] * 12, "t": t.tolist()}
    return [
        ("plan", _doc(object_id="fuzzobj", n_samples=60, top_k=2), None),
        ("plan", _doc(n_samples=60, top_k=2, friction="uniform:0.5"), mesh),
        ("compare", _doc(object_id="fuzzobj", uniform_mu=0.5, n_samples=60, top_k=2), None),
        ("estimate", _doc(trace=trace, n_materials=2, params={"max_iter": 30}), cloud),
        ("mesh", _doc(depth=5), est.to_ply()),
        ("next_stroke", _doc(touched_xyz=[[0.5, 0.0, 0.06]], n_candidates=200,
                             length=[0.01, 0.03]), est.to_ply()),
        ("objects/fuzzput", _doc(op="put"), mesh),
        ("objects/fuzzobj", b"", None),
        ("objects", b"", None),
        ("objects/fuzzput", _doc(op="delete"), None),
        ("health", _doc(request_id="r1"), None),
    ]


def request_inputs(n: int, seed: int):
    """Yield ``n`` requests: the seeds unchanged first, then mutated ones."""
    seeds = request_seeds()
    rng = np.random.default_rng(seed)
    for i in range(n):
        if i < len(seeds):
            yield seeds[i]
            continue
        key, doc, blob = seeds[int(rng.integers(len(seeds)))]
        r = rng.random()
        if r < 0.1:
            key = _HOSTILE_KEYS[int(rng.integers(len(_HOSTILE_KEYS)))]
        elif r < 0.3 and blob is not None:
            blob = mutate(blob, rng, ("bytes", "ply"))
        else:
            doc = mutate(doc or _doc(), rng, ("json", "json", "bytes"))
        yield key, doc, blob


def send(session, prefix: str, key: str, doc: bytes, blob: bytes | None,
         timeout: float = 2 * HANG_S) -> tuple[str, float, str]:
    """Send one request; return ``(outcome, seconds, detail)``."""
    t0 = time.perf_counter()
    payload, attachment = (blob, doc) if blob is not None else (doc, None)
    kw = {} if attachment is None else {"attachment": attachment}
    try:
        replies = list(session.get(f"{prefix}/{key}", payload=payload, timeout=timeout, **kw))
    except Exception as exc:  # zenoh refused the selector on this side: never sent
        return "input_error", time.perf_counter() - t0, f"not sent: {exc}"
    seconds = time.perf_counter() - t0
    if not replies:
        return "hang", seconds, "no reply"
    if len(replies) > 1 and key not in ("objects/*", "objects/**", "objects/$*"):
        return "crash", seconds, f"{len(replies)} replies"
    r = replies[0]
    if r.ok is not None:
        outcome, detail = "valid", ""
    else:
        body = r.err.payload.to_bytes()
        try:
            code = json.loads(body)["code"]
        except (ValueError, KeyError, TypeError):
            return "crash", seconds, f"unreadable error reply {body[:120]!r}"
        outcome = "crash" if code == "internal" else "input_error"
        detail = body[:300].decode("utf-8", "replace") if code == "internal" else ""
    if seconds > HANG_S:
        return "hang", seconds, f"answered after {seconds:.1f} s"
    return outcome, seconds, detail


def fuzz_service(n: int, seed: int, *, workers: int = 2) -> Counts:
    """Return the counts of ``n`` requests to a fresh replica."""
    counts = Counts(REQUEST_TARGET)
    with running_replica(workers) as (session, prefix, _):
        for key, doc, blob in request_inputs(n, seed):
            outcome, seconds, detail = send(session, prefix, key, doc, blob)
            counts.add(outcome, seconds, detail, pack(key, doc, blob))
    return counts


def pack(key: str, doc: bytes, blob: bytes | None) -> bytes:
    """Return one request as corpus bytes: a JSON line (key, document), then the blob."""
    head = {"key": key, "doc_b64": base64.b64encode(doc).decode(), "blob": blob is not None}
    return json.dumps(head).encode() + b"\n" + (blob or b"")


def unpack(data: bytes) -> tuple[str, bytes, bytes | None]:
    """Return the ``(key, document, blob)`` that :func:`pack` wrote."""
    line, _, blob = data.partition(b"\n")
    head = json.loads(line)
    return head["key"], base64.b64decode(head["doc_b64"]), blob if head["blob"] else None
