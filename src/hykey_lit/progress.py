"""Progress bars that keep a log readable: on a terminal they redraw as usual; written to a file or a pipe
(``fit ... > log.txt``, a sweep worker, CI) they print one line every ``LOG_INTERVAL_S`` seconds at most, so that
a log holds a few lines a minute, not a redraw per step run together by carriage returns."""

from __future__ import annotations

import sys
from typing import Any

from tqdm import tqdm

LOG_INTERVAL_S = 30.0


def to_terminal(stream: Any = None) -> bool:
    stream = sys.stderr if stream is None else stream
    return bool(getattr(stream, "isatty", lambda: False)())


class _Lines:
    """A stream for tqdm that turns each redraw into a line of its own."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> None:
        text = text.replace("\r", "").rstrip("\n")
        if text.strip():
            self.stream.write(text + "\n")

    def flush(self) -> None:
        self.stream.flush()


def progress_options(stream: Any = None) -> dict[str, Any]:
    """tqdm keyword arguments for ``stream`` (default stderr): none on a terminal; else one line per update, at
    most one every ``LOG_INTERVAL_S`` seconds (and the last)."""
    stream = sys.stderr if stream is None else stream
    if to_terminal(stream):
        return {}
    return {"file": _Lines(stream), "mininterval": LOG_INTERVAL_S, "maxinterval": LOG_INTERVAL_S, "ascii": True}


def progress_bar(iterable: Any = None, **kwargs: Any) -> tqdm:
    """``tqdm`` with ``progress_options``."""
    return tqdm(iterable, **{**progress_options(), **kwargs})
