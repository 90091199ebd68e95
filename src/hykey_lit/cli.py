"""The error boundary every command runs inside (``python -m hykey_lit.<command>``).

A refusal of this project's own (bad data, config, checkpoint, storage, paths) and Lightning's and Optuna's
misconfiguration errors reach the user as one line, ``error: <file or key>: <what is wrong>``, with exit status
2 and no traceback; ``--debug`` on the command line (or ``HYKEY_DEBUG=1``) shows the traceback instead.
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import errno
import os
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from .errors import Refusal

REFUSAL_STATUS = 2
# the refusals a data loader worker re-raises as text (the original class is lost on the way)
REFUSAL_NAMES = ("SceneError", "ConfigError", "CheckpointError", "SweepSpecError")
# OS errors that are the user's environment, not a bug: a full or read-only disk, a missing or forbidden path,
# a symlink loop, a name that is a folder
_ENVIRONMENT_ERRNOS = {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.ENOENT, errno.ELOOP,
                       errno.EISDIR, errno.ENOTDIR, errno.EDQUOT, errno.ENAMETOOLONG, errno.EEXIST}


def one_line(text: str) -> str:
    return " ".join(str(text).split())


def refusal(err: BaseException) -> str | None:
    """The one-line message of an error that is a refusal, or None for a bug."""
    from lightning.fabric.utilities.exceptions import MisconfigurationException

    text = str(err)
    if "Original Traceback" in text:  # raised in a data loader worker: the original error is the last line
        last = [line for line in text.splitlines() if line.strip()][-1]
        name, _, message = last.partition(": ")
        if name.rsplit(".", 1)[-1] in REFUSAL_NAMES:
            return one_line(message)
        return None
    if isinstance(err, (Refusal, MisconfigurationException)):  # data, config, checkpoint, sweep file; Lightning's
        return one_line(text)
    try:
        from optuna.exceptions import StorageInternalError
    except ImportError:  # pragma: no cover - optuna is a dependency
        return None
    if isinstance(err, StorageInternalError):
        cause = err.__cause__ or err.__context__
        return one_line(f"the study's storage: {cause or err}")
    if isinstance(err, OSError) and err.errno in _ENVIRONMENT_ERRNOS:
        where = f"{err.filename}: " if err.filename else ""
        return one_line(f"{where}{err.strerror or err}")
    return None


def run_command(main: Callable[[], Any]) -> NoReturn:
    """Run a command's ``main()`` inside the boundary and exit with its status."""
    debug = os.environ.get("HYKEY_DEBUG", "") not in ("", "0") or "--debug" in sys.argv
    while "--debug" in sys.argv:
        sys.argv.remove("--debug")
    try:
        result = main()
    except SystemExit as stop:
        if isinstance(stop.code, str):  # a command's own one-line refusal
            print(one_line(stop.code), file=sys.stderr)
            sys.exit(REFUSAL_STATUS)
        raise
    except KeyboardInterrupt:
        raise
    except Exception as err:
        message = None if debug else refusal(err)
        if message is None:
            raise
        print(f"error: {message}", file=sys.stderr)
        sys.exit(REFUSAL_STATUS)
    sys.exit(result if isinstance(result, int) else 0)


def command_entry(main: Callable[[], Any]) -> Callable[[], NoReturn]:
    """A command's ``cli``: its ``main`` run inside the boundary (``python -m`` and the console scripts)."""
    def cli() -> NoReturn:
        run_command(main)

    cli.__doc__ = f"``{main.__module__}.main`` inside the error boundary."
    return cli
