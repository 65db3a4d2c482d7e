"""Writing files so that a crash never leaves a half-written one, and nothing a user
has is overwritten unless asked.

The one overwrite policy of every ``fgrasp`` command: :func:`check_output`
(a file) and :func:`check_output_dir` (a folder a command fills) refuse an
existing output unless ``--force`` was given, before any work is done;
:func:`removing_new_dirs` takes away the folders a failed command created, so a
failure leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
import threading

from .errors import InputError

__all__ = ["atomic_write", "check_output", "check_output_dir", "removing_new_dirs"]

_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    """Return the process umask without changing it for other threads (Linux), else the
    usual set-and-restore under a lock."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def atomic_write(path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory,
    synced and then renamed over the target; the temporary file is removed on failure.

    The file gets the mode an ordinary ``open(path, "w")`` would give it (an
    existing file keeps its own; a new one ``0o666`` less the umask), not the
    ``0o600`` of a temporary file.

    Parameters
    ----------
    path : str or os.PathLike
    data : bytes or str
        Text is written as UTF-8.
    """
    path = os.fspath(path)
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    directory = os.path.dirname(os.path.abspath(path))
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        mode = 0o666 & ~_umask()
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp",
                               dir=directory)
    try:
        with os.fdopen(fd, "wb") as fh:
            os.fchmod(fh.fileno(), mode)
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _field(option: str) -> str:
    return option.lstrip("-").replace("-", "_") or "output"


def check_output(path, *, force: bool, option: str = "-o") -> None:
    """Refuse ``path`` as an output file unless it can be written as asked.

    Raises
    ------
    InputError
        ``code="exists"`` when the file exists and ``force`` is false;
        ``"format"`` when it is a directory; ``"missing"`` when its directory
        does not exist. ``option`` (``"-o"``, ``"--png"``) names it in the message.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise InputError(f"{option} {path}: is a directory, not a file", field=_field(option),
                         code="format")
    if os.path.lexists(path) and not force:
        raise InputError(f"{option} {path}: exists; pass --force to overwrite it",
                         field=_field(option), code="exists")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise InputError(f"{option} {path}: directory {parent} does not exist",
                         field=_field(option), code="missing")


def check_output_dir(path, *, force: bool, option: str = "-o") -> None:
    """Refuse ``path`` as a folder a command fills: it must be new or empty, unless ``force``.

    Raises
    ------
    InputError
        ``code="exists"`` for a non-empty folder without ``force``; ``"format"``
        when ``path`` is a file.
    """
    path = os.fspath(path)
    if os.path.lexists(path) and not os.path.isdir(path):
        raise InputError(f"{option} {path}: is a file, not a directory", field=_field(option),
                         code="format")
    if os.path.isdir(path) and os.listdir(path) and not force:
        raise InputError(f"{option} {path}: directory exists and is not empty; pass --force "
                         f"to write into it (files of the same name are replaced)",
                         field=_field(option), code="exists")


def _topmost_missing(path: str) -> str:
    """Return the highest folder of ``path`` that does not exist yet (``path`` itself when
    its parent exists): the one a ``makedirs(path)`` would create first."""
    while not os.path.lexists(os.path.dirname(path)) and os.path.dirname(path) != path:
        path = os.path.dirname(path)
    return path


@contextlib.contextmanager
def removing_new_dirs(*paths):
    """Run the body; if it fails, remove those of ``paths`` that did not exist before
    and are still empty (with empty folders inside), and the folders above them made for
    them (``--data-dir new/data``), so a failure leaves no folder behind."""
    new = [_topmost_missing(os.path.abspath(os.fspath(p))) for p in paths
           if p and not os.path.lexists(p)]
    try:
        yield
    except BaseException:
        for top in new:
            if not os.path.isdir(top):
                continue
            for root, _, _ in sorted(os.walk(top), key=lambda w: -len(w[0])):
                with contextlib.suppress(OSError):
                    os.rmdir(root)  # only ever removes an empty folder
        raise
