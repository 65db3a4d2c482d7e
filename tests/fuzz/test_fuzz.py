"""Every reader survives hostile input: a bounded, seeded fuzz run per reader, the replay of
every crash input found so far (``tests/fuzz_corpus/``), and Hypothesis properties of the
bounded JSON reader and the request decoder.

``make fuzz`` runs the long version (>= 2,000 inputs per reader, counts printed).
"""

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fgrasp_core.checks import InputError
from fgrasp_core.jsonio import loads_bounded
from grasp_service.schema import ErrorCode, Limits, ServiceError, decode_request

from .runner import HANG_S, fuzz, fuzz_pool, run_input
from .targets import TARGETS, corpus_dir

#: Inputs per reader in ``make test`` (seeded: the same inputs every run).
N_TEST = 150
SEED = 2024


@pytest.fixture(scope="module")
def pool():
    with fuzz_pool(2) as pb:
        yield pb


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_bounded_fuzz_run_gives_a_result_or_an_input_error(pool, target):
    p, base = pool
    counts = fuzz(target, N_TEST, SEED, p, base)
    assert counts.inputs == N_TEST
    assert counts.crashes == 0, counts.failures[:3]
    assert counts.hangs == 0, counts.failures[:3]
    assert counts.slowest_s < HANG_S
    # the unmutated seeds are valid, and the mutations do reach the refusals
    assert counts.valid >= len(TARGETS[target].seeds())
    assert counts.input_error > N_TEST // 3


def _corpus(target: str) -> list[Path]:
    return sorted((corpus_dir() / target).glob("*.bin"))


def test_corpus_holds_the_reported_crashes():
    names = {p.name for p in corpus_dir().rglob("issue17_*.bin")}
    assert {"issue17_empty_element_999999999999.bin", "issue17_underscore_count_1_000_001.bin",
            "issue17_negative_binary_face_count.bin", "issue17_tube_segments_1e308.bin",
            "issue17_400_digit_integer.bin", "issue17_nested_1000.bin"} <= names
    for target in TARGETS:
        assert _corpus(target) or target in ("zenoh_config",), target


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_corpus_replays_without_crash(pool, target):
    """Every input that ever crashed or hung a reader now gives a result or an InputError;
    the first reported crashing inputs (the issue17_* files) are refused outright."""
    files = _corpus(target)
    p, base = pool
    counts = fuzz(target, len(files), 0, p, base, inputs=[f.read_bytes() for f in files])
    assert counts.crashes == 0, counts.failures[:3]
    assert counts.hangs == 0, counts.failures[:3]
    for f in files:
        if f.name.startswith("issue17_"):
            outcome, _, detail = run_input(target, f.read_bytes(), base)
            assert outcome == "input_error", (f.name, outcome, detail)


def test_the_60_byte_ply_is_refused_at_once():
    from fgrasp_core.ply import read_ply

    data = (corpus_dir() / "ply" / "issue17_empty_element_999999999999.bin").read_bytes()
    assert data == b"ply\nformat ascii 1.0\nelement junk 999999999999\nend_header\n"
    with pytest.raises(InputError, match=r"element 'junk' declares 999999999999 rows"):
        read_ply(data)
    # under the count limit, an element with rows but no properties is refused too
    with pytest.raises(InputError, match=r"declares 2000000000 rows but no properties"):
        read_ply(data.replace(b"999999999999", b"2000000000"))


# ------------------------------------------------------------------ Hypothesis properties

def _refusal(fn, *args):
    """Return the InputError / ServiceError ``fn(*args)`` raised, None when it returned."""
    try:
        fn(*args)
    except (InputError, ServiceError) as exc:
        return exc
    return None


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**63), 2**63 - 1)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=30),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=5),
    max_leaves=40)


@settings(max_examples=200, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(_json)
def test_bounded_reader_round_trips_every_json_value_within_bounds(value):
    text = json.dumps(value)
    assert loads_bounded(text) == value
    assert loads_bounded(text.encode()) == value


@settings(max_examples=300, derandomize=True, deadline=None)
@given(st.binary(max_size=200))
def test_bounded_reader_gives_a_value_or_an_input_error_for_any_bytes(data):
    exc = _refusal(loads_bounded, data)
    if exc is not None:
        assert exc.code in ("format", "too_large", "nan", "range")
        assert len(str(exc)) <= 2000


@settings(max_examples=200, derandomize=True, deadline=None)
@given(st.dictionaries(st.sampled_from(["version", "object_id", "n_samples", "top_k", "seed",
                                        "friction", "deadline_ms", "params", "trace", "x"]),
                       _json, max_size=6))
def test_request_decoder_never_fails_internally(doc):
    """Any JSON document decodes or is refused with a request-side error code."""
    doc = {"version": "fgrasp/1", **doc}
    for message in ("plan-request", "estimate-request", "objects-request"):
        exc = _refusal(decode_request, message, json.dumps(doc).encode(), None, Limits())
        if exc is not None:
            assert exc.code in (ErrorCode.MALFORMED, ErrorCode.VERSION, ErrorCode.SCHEMA,
                                ErrorCode.INVALID, ErrorCode.TOO_LARGE), exc


def test_bounds_are_checked_before_parsing():
    """Deep nesting, long numbers and long strings are refused by the scan, naming the
    line; NaN, overflow and int64 overflow name the field."""
    with pytest.raises(InputError, match=r"nests 1000 levels deep at line 1.*limit of 64"):
        loads_bounded(b"[" * 1000 + b"]" * 1000)
    with pytest.raises(InputError, match=r"number of 5000 characters") as ei:
        loads_bounded(b'{"seed": ' + b"9" * 5000 + b"}")
    assert ei.value.code == "too_large"
    with pytest.raises(InputError, match=r"string of 70000 bytes at line 2"):
        loads_bounded(b'{\n"a": "' + b"x" * 70000 + b'"}')
    with pytest.raises(InputError, match=r"a\[1\]\.b is 1e400, which overflows") as ei:
        loads_bounded(b'{"a": [0, {"b": 1e400}]}')
    assert (ei.value.field, ei.value.code) == ("a[1].b", "nan")
    with pytest.raises(InputError, match=r"outside the 64-bit integer range") as ei:
        loads_bounded(b'{"n": 9223372036854775808}')
    assert ei.value.code == "range"
    with pytest.raises(InputError, match=r"key 'seed' appears twice"):
        loads_bounded(b'{"seed": 1, "seed": 2}')
    with pytest.raises(InputError, match=r"not UTF-8 text \(byte 8, line 2 column 3\)"):
        loads_bounded(b'{"a":\n"x\xffy"}')
    # a quote escaped inside a string does not end it; brackets inside strings do not nest
    assert loads_bounded(b'{"a": "\\"[[[[", "b": "\\\\"}') == {"a": '"[[[[', "b": "\\"}
    assert math.isclose(loads_bounded(b"1e308"), 1e308)
