"""The error a user's bad input raises, and message clipping: no numpy, so the command
line can name errors without loading the numerical stack (:mod:`fgrasp_core.checks`
re-exports both)."""

from __future__ import annotations

__all__ = ["InputError", "clip", "MAX_MESSAGE_CHARS"]


#: Error messages are cut to this many characters: a 50 MB value must not become a 50 MB line.
MAX_MESSAGE_CHARS = 2000


def clip(text: str, limit: int = 200) -> str:
    """Return ``text`` cut to about ``limit`` characters, saying how many were left out."""
    text = str(text)
    if len(text) <= limit:
        return text
    keep = max(limit - 40, 1)
    return f"{text[:keep]}... ({len(text) - keep} more characters)"


class InputError(ValueError):
    """Bad input given by a user: names the field and what is wrong with it.

    Attributes
    ----------
    field : str
        The name of the argument, file property or message field at fault.
    code : str
        A machine-readable error code (``"shape"``, ``"nan"``, ``"range"``,
        ``"units"``, ``"missing"``, ``"empty"``, ``"format"``, ``"too_large"``).

    The message and the field are cut to :data:`MAX_MESSAGE_CHARS` and 200
    characters (see :func:`clip`).
    """

    def __init__(self, message: str, *, field: str = "", code: str = "invalid"):
        super().__init__(clip(message, MAX_MESSAGE_CHARS))
        self.field = clip(field, 200)
        self.code = code
