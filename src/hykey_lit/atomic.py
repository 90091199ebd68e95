"""Writes that are atomic on the file system they land on: a file is written beside its target under a hidden
temporary name, flushed to the disk, and renamed into place only when complete. A failed write (a full disk,
an interrupt) leaves the target as it was and no file that looks finished.

Lightning's own checkpoint write goes through an fsspec transaction whose temporary file lies in the system's
temporary folder; on another file system the final "move" is a copy, which a full disk cuts short.
"""

from __future__ import annotations

import io
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO

import torch
from lightning.pytorch.plugins.io import TorchCheckpointIO


@contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``target`` for a file or a folder; on success it replaces ``target`` (a
    folder that was there is removed only after the new one is in place), on failure it is removed."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    partial = target.with_name(f".{target.name}.partial-{os.getpid()}")
    try:
        yield partial
        if partial.is_dir():
            old = target.with_name(f".{target.name}.old-{os.getpid()}")
            if target.exists():
                os.replace(target, old)
            os.replace(partial, target)
            shutil.rmtree(old, ignore_errors=True)
            return
        with open(partial, "rb") as f:
            os.fsync(f.fileno())
        os.replace(partial, target)
    except BaseException as err:
        if partial.is_dir():
            shutil.rmtree(partial, ignore_errors=True)
        else:
            partial.unlink(missing_ok=True)
        if isinstance(err, OSError) and err.errno is not None and err.filename in (None, str(partial)):
            # a write() that fails (a full disk) names no file: name the one the user asked for
            raise OSError(err.errno, err.strerror or str(err), str(target)) from err
        raise


def atomic_write(target: str | Path, write: Callable[[BinaryIO], Any]) -> Path:
    """``write(f)`` into a binary file that becomes ``target`` only when complete."""
    with atomic_path(target) as partial, open(partial, "wb") as f:
        write(f)
    return Path(target)


def atomic_write_text(target: str | Path, text: str) -> Path:
    return atomic_write(target, lambda f: f.write(text.encode()))


def atomic_torch_save(obj: Any, target: str | Path) -> Path:
    """``torch.save`` that becomes ``target`` only when complete. Serialised in memory first: torch's zip writer
    turns a full disk into an unreadable ``RuntimeError`` (unexpected pos), a plain write into ENOSPC."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return atomic_write(target, lambda f: f.write(buffer.getbuffer()))


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning checkpoints written with ``atomic_torch_save`` (remote URLs keep Lightning's own write)."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: Any, storage_options: Any | None = None) -> None:
        if storage_options is not None or "://" in str(path):
            super().save_checkpoint(checkpoint, path, storage_options)
            return
        atomic_torch_save(checkpoint, path)
