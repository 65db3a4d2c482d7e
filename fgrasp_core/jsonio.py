"""One bounded JSON reader for every JSON input: files, service requests, traces.

Python's ``json`` module parses whatever it is given: 1000 nested brackets end
in a RecursionError, a 5000-digit integer in a ValueError, ``1e400`` becomes
infinity, ``NaN`` is accepted, a 50 MB string is kept and later echoed into
error messages. :func:`loads_bounded` first scans the bytes (vectorised, no
Python loop per character) and refuses, before parsing, a document that nests
deeper than ``max_depth``, holds a string longer than ``max_string`` bytes or a
number token longer than ``max_number`` characters; it then parses with
hooks that refuse NaN / Infinity, floats that overflow to infinity, integers
outside int64 and duplicate keys in one object. Every refusal is an
:class:`~fgrasp_core.checks.InputError` naming the source and, where there
is one, the field (``parts[0].shapes[1].position[2]``) or the line.
"""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np

from .checks import InputError, clip

__all__ = ["JSON_LIMITS", "loads_bounded", "read_json", "check_json5_file"]

#: Default bounds: document bytes, nesting depth, one string's bytes, one number's characters.
JSON_LIMITS = {"max_bytes": 64 * 1024 * 1024, "max_depth": 64, "max_string": 64 * 1024,
               "max_number": 100}
_INT64 = 2 ** 63


class _Bad:
    """A value the parser met that is refused, kept to find where it sits."""

    __slots__ = ("text", "why")

    def __init__(self, text: str, why: str):
        self.text, self.why = text, why


def _line_of(data: bytes, offset: int) -> tuple[int, int]:
    line = data.count(b"\n", 0, offset) + 1
    col = offset - (data.rfind(b"\n", 0, offset) + 1) + 1
    return line, col


def _utf8(raw: bytes, where: str, field: str) -> str:
    """Return ``raw`` decoded; invalid UTF-8 is an InputError naming the byte and line."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line, col = _line_of(raw, exc.start)
        raise InputError(f"{where}: not UTF-8 text (byte {exc.start}, line {line} column "
                         f"{col})", field=field, code="format") from None


def _scan(data: bytes) -> tuple[int, int, int, int, int, int]:
    """Return ``(depth, depth_at, longest_string, string_at, longest_number, number_at)``
    of JSON bytes, exact for valid JSON (backslashes only occur inside strings)."""
    b = np.frombuffer(data, dtype=np.uint8)
    n = len(b)
    quotes = np.flatnonzero(b == 34)
    slashes = np.flatnonzero(b == 92)
    if quotes.size and slashes.size:
        # a quote is escaped when an odd run of backslashes ends just before it
        brk = np.flatnonzero(np.diff(slashes) != 1) + 1
        run_start = slashes[np.r_[0, brk]]
        run_end = slashes[np.r_[brk - 1, len(slashes) - 1]]
        k = np.searchsorted(run_end, quotes - 1)
        k = np.minimum(k, len(run_end) - 1)
        ends_before = run_end[k] == quotes - 1
        run_len = np.where(ends_before, run_end[k] - run_start[k] + 1, 0)
        quotes = quotes[run_len % 2 == 0]
    opens, closes = quotes[0::2], quotes[1::2]
    lengths = closes - opens[: len(closes)] - 1
    if len(opens) > len(closes):  # an unterminated string runs to the end
        lengths = np.append(lengths, n - opens[-1] - 1)
    longest, longest_at = 0, 0
    if lengths.size:
        i = int(np.argmax(lengths))
        longest, longest_at = int(lengths[i]), int(opens[i])

    def outside(pos: np.ndarray) -> np.ndarray:
        return pos[np.searchsorted(quotes, pos, side="right") % 2 == 0]

    brackets = outside(np.flatnonzero((b == 91) | (b == 123) | (b == 93) | (b == 125)))
    depth, depth_at = 0, 0
    if brackets.size:
        level = np.cumsum(np.where((b[brackets] == 91) | (b[brackets] == 123), 1, -1))
        i = int(np.argmax(level))
        depth, depth_at = int(level[i]), int(brackets[i])
    digit = (b >= 48) & (b <= 57)
    numeric = digit | (b == 45) | (b == 43) | (b == 46) | (b == 101) | (b == 69)
    edges = np.diff(np.concatenate(([0], numeric.view(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    keep = np.searchsorted(quotes, starts, side="right") % 2 == 0
    starts, ends = starts[keep], ends[keep]
    number, number_at = 0, 0
    if starts.size:
        i = int(np.argmax(ends - starts))
        number, number_at = int(ends[i] - starts[i]), int(starts[i])
    return depth, depth_at, longest, longest_at, number, number_at


def _path_text(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _find_bad(obj, path=()):
    stack = [(obj, path)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, _Bad):
            return where, value
        if isinstance(value, dict):
            stack.extend((v, (*where, k)) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend((v, (*where, i)) for i, v in reversed(list(enumerate(value))))
    return None


def loads_bounded(data: bytes | bytearray | memoryview | str, where: str = "JSON", *,
                  field: str = "", max_bytes: int | None = None, max_depth: int | None = None,
                  max_string: int | None = None, max_number: int | None = None):
    """Return the JSON value of ``data`` within bounds; anything else is an InputError.

    Parameters
    ----------
    data : bytes or str
        UTF-8 JSON text.
    where : str
        Names the source in messages (a file name, ``"plan-request"``).
    field : str
        ``field`` of errors that have no path of their own (a bad byte, bad syntax).
    max_bytes, max_depth, max_string, max_number : int, optional
        Defaults in :data:`JSON_LIMITS`.

    Raises
    ------
    InputError
        ``code="format"`` (not UTF-8, not JSON, duplicate key), ``"too_large"``
        (over a bound; nothing was parsed), ``"nan"`` (NaN, Infinity, a float
        that overflows), ``"range"`` (an integer outside int64). ``field`` is the
        path of the value at fault when there is one.
    """
    lim = {**JSON_LIMITS, **{k: v for k, v in (("max_bytes", max_bytes),
                                                ("max_depth", max_depth),
                                                ("max_string", max_string),
                                                ("max_number", max_number)) if v is not None}}
    raw = data.encode("utf-8", "surrogatepass") if isinstance(data, str) else bytes(data)
    if len(raw) > lim["max_bytes"]:
        raise InputError(f"{where}: {len(raw)} bytes of JSON, more than the limit of "
                         f"{lim['max_bytes']}", field=field, code="too_large")
    text = _utf8(raw, where, field)
    depth, d_at, string, s_at, number, n_at = _scan(raw)
    for value, at, limit, what in ((depth, d_at, lim["max_depth"], "nests"),
                                   (string, s_at, lim["max_string"], "has a string of"),
                                   (number, n_at, lim["max_number"], "has a number of")):
        if value > limit:
            line, col = _line_of(raw, at)
            unit = {"nests": "levels deep", "has a string of": "bytes",
                    "has a number of": "characters"}[what]
            raise InputError(f"{where}: {what} {value} {unit} at line {line} column {col}, "
                             f"more than the limit of {limit}", field=field, code="too_large")
    bad = []

    def constant(text):
        bad.append(1)
        return _Bad(text, "is not a finite number")

    def floating(text):
        v = float(text)
        if math.isfinite(v):
            return v
        bad.append(1)
        return _Bad(text, "overflows a double")

    def integer(text):
        v = int(text)
        if -_INT64 <= v < _INT64:
            return v
        bad.append(1)
        return _Bad(text, "is outside the 64-bit integer range")

    def pairs(items):
        out = dict(items)
        if len(out) != len(items):
            seen = set()
            dup = next(k for k, _ in items if k in seen or seen.add(k))
            raise InputError(f"{where}: key {clip(repr(dup), 80)} appears twice in one "
                             f"object", field=field or str(dup)[:80], code="format")
        return out

    try:
        doc = json.loads(text, parse_constant=constant, parse_float=floating,
                         parse_int=integer, object_pairs_hook=pairs)
    except InputError:
        raise
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: not valid JSON ({exc.msg} at line {exc.lineno} column "
                         f"{exc.colno})", field=field, code="format") from None
    except (RecursionError, ValueError) as exc:  # only for invalid JSON the scan misjudged
        raise InputError(f"{where}: not valid JSON ({clip(str(exc), 200)})", field=field,
                         code="format") from None
    if bad:
        hit = _find_bad(doc)
        if hit is not None:
            path, value = hit
            name = _path_text(path) or "value"
            code = "range" if "integer" in value.why else "nan"
            rule = "integers must fit in 64 bits" if code == "range" else \
                "numbers must be finite"
            raise InputError(f"{where}: {name} is {clip(value.text, 40)}, which {value.why}; "
                             f"{rule}", field=_path_text(path) or field, code=code)
    return doc


def read_json(path, what: str = "file", **limits):
    """Return the JSON value of the file at ``path`` (see :func:`loads_bounded`).

    The file's size is checked before it is read. ``what`` names the input in
    the ``field`` of errors (``"trace"``, ``"object"``, ``"grasps"``).

    Raises
    ------
    InputError
        ``code="missing"`` when the file cannot be read, else as :func:`loads_bounded`.
    """
    max_bytes = limits.get("max_bytes") or JSON_LIMITS["max_bytes"]
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > max_bytes:
                raise InputError(f"{path}: {size} bytes, more than the limit of {max_bytes} "
                                 f"for a JSON file", field=what, code="too_large")
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})", field=what,
                         code="missing") from None
    return loads_bounded(data, str(path), field=what, **limits)


#: Tokens of JSON5 that can hide brackets: strings of either quote, both comment forms.
_JSON5_TOKENS = re.compile(r'"(?:[^"\\\n]|\\.)*"|\'(?:[^\'\\\n]|\\.)*\''
                           r"|//[^\n]*|/\*.*?\*/|[\[\]{}]", re.S)


def check_json5_file(path, what: str = "config", *, max_bytes: int = 1 << 20,
                     max_depth: int = 64) -> bytes:
    """Return the bytes of a JSON5 file (a zenoh config) after bounding it for its parser.

    A config is handed to a parser that recurses per nesting level in native
    code, where a stack overflow ends the process rather than raising, so
    before that the file must be a regular file of at most ``max_bytes``, UTF-8,
    and nest at most ``max_depth`` levels (brackets outside strings and comments).

    Raises
    ------
    InputError
        ``code="missing"`` (cannot read), ``"too_large"``, ``"format"`` (not UTF-8).
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"{what} {path}: cannot read ({exc.strerror or exc})", field=what,
                         code="missing") from None
    if len(data) > max_bytes:
        raise InputError(f"{what} {path}: more than {max_bytes} bytes; not a config file",
                         field=what, code="too_large")
    text = _utf8(data, f"{what} {path}", what)
    level = 0
    for m in _JSON5_TOKENS.finditer(text):
        tok = m.group()
        if tok in "[{":
            level += 1
            if level > max_depth:
                line, col = _line_of(data, len(text[:m.start()].encode()))
                raise InputError(f"{what} {path}: nests more than {max_depth} levels deep "
                                 f"(line {line} column {col})", field=what, code="too_large")
        elif tok in "]}":
            level -= 1
    return data
