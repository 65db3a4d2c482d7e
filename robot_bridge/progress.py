"""Progress of long robot work on stderr: a tqdm bar with what is happening now.

The experiments and ``fgrasp explore --active`` take from seconds to half an
hour; a bar counts the units done (strokes, runs) and its postfix names the
stage in progress (``hammer seed 1: active stroke 2/3, estimate``). No bar is
drawn when stderr is not a terminal (logs, CI); lines written through
:meth:`StageProgress.write` are printed either way, without breaking the bar.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

__all__ = ["StageProgress", "StageCallback"]

#: ``on_stage(stage, done)``: ``stage`` says what starts now, ``done`` how many
#: units (strokes) are finished. Long loops take one as ``on_stage=``.
StageCallback = Callable[[str, int], None]


class StageProgress:
    """A progress bar on stderr counting ``total`` units, showing the current stage.

    Parameters
    ----------
    total : int
        Units of work (strokes, runs).
    desc : str
        What the bar counts, shown before it.
    unit : str
        The unit's name.
    enabled : bool, optional
        Draw the bar; default: when stderr is a terminal.
    lines : bool
        Print what :meth:`write` is given (False: nothing at all on stderr).
    """

    def __init__(self, total: int, desc: str, unit: str, *, enabled: bool | None = None,
                 lines: bool = True):
        from tqdm import tqdm

        self.enabled = sys.stderr.isatty() if enabled is None else bool(enabled)
        self._tqdm = tqdm
        self.t0 = time.perf_counter()
        self.bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr,
                        disable=not self.enabled, dynamic_ncols=True, leave=True)
        self.lines = bool(lines)

    def stage(self, text: str) -> None:
        """Show ``text`` as what is happening now."""
        self.bar.set_postfix_str(text, refresh=True)

    def advance(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        self.bar.update(n)

    def set_done(self, n: int) -> None:
        """Set the units done to ``n``."""
        self.bar.n = int(n)
        self.bar.refresh()

    def callback(self, label: str = "", budget: int | None = None, *,
                 counts_strokes: bool = False) -> StageCallback:
        """Return an ``on_stage`` callback that shows ``label`` and the stroke in progress.

        ``budget`` (strokes per run) turns ``done`` into ``stroke i/budget``;
        ``counts_strokes``: the bar's units are these strokes (its count follows ``done``).
        """
        def on_stage(stage: str, done: int) -> None:
            if counts_strokes:
                self.set_done(done)
            of = f"/{budget}" if budget else ""
            self.stage(f"{label}{': ' if label else ''}stroke {done + 1}{of}, {stage}"
                       if stage != "capture" else f"{label}{': ' if label else ''}capture")

        return on_stage

    def write(self, line: str) -> None:
        """Print one line on stderr above the bar (unless made with ``lines=False``)."""
        if self.lines:
            self._tqdm.write(line, file=sys.stderr)

    @property
    def seconds(self) -> float:
        """Seconds since the bar was made."""
        return time.perf_counter() - self.t0

    def close(self) -> None:
        self.bar.close()

    def __enter__(self) -> StageProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
