"""What every ``fgrasp`` sub-command shares on the command line: worked examples
at the end of ``--help``, and the check that an output file's name says the
format the command writes.

Each package registers its own sub-commands; this module sits at the bottom of
the import chain so all of them can use it.
"""

from __future__ import annotations

import argparse
import os

from .errors import InputError

__all__ = ["ExamplesHelpFormatter", "with_examples", "check_output_suffix"]


class ExamplesHelpFormatter(argparse.HelpFormatter):
    """Wrap prose paragraphs as argparse does, but keep indented lines (commands) as
    they are written, so an epilog of examples can be copied and run."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        lines = []
        for line in text.splitlines():
            if not line.strip() or line.startswith("  "):
                lines.append(indent + line)
            else:
                lines.append(super()._fill_text(line, width, indent))
        return "\n".join(lines)


def with_examples(*commands: str, note: str | None = None) -> dict:
    """Return the ``add_parser`` keywords that end ``--help`` with ``commands``.

    Parameters
    ----------
    commands : str
        Command lines, each shown indented under ``examples:``; a ``#`` part is
        kept as a comment.
    note : str, optional
        A paragraph after the examples.

    Returns
    -------
    dict
        ``epilog`` and ``formatter_class``, to pass as ``add_parser(..., **kw)``.
    """
    text = "examples:\n" + "\n".join(f"  {c}" for c in commands)
    if note:
        text += "\n\n" + note
    return {"epilog": text, "formatter_class": ExamplesHelpFormatter}


def check_output_suffix(path: str | None, suffixes: tuple[str, ...], option: str,
                        what: str) -> None:
    """Raise InputError unless ``path`` (when given) ends in one of ``suffixes``.

    A command that writes one format refuses a name that promises another
    (``-o est.txt`` for a PLY), rather than writing PLY bytes under it.

    Parameters
    ----------
    path : str or None
        The file name the user gave; None passes.
    suffixes : tuple of str
        Accepted endings, lower case with the dot (``(".ply",)``); compared
        case-insensitively.
    option : str
        The option as the user typed it (``"-o"``, ``"--export-out"``).
    what : str
        The format written, for the message (``"a PLY point cloud"``).
    """
    if path is None:
        return
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext not in suffixes:
        want = " or ".join(suffixes)
        got = f"ends in {ext!r}" if ext else "has no extension"
        raise InputError(f"{option} {path}: this writes {what}, but the name {got}; give a "
                         f"name ending in {want}", field=option.lstrip("-").replace("-", "_"),
                         code="format")

