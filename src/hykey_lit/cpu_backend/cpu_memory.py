"""Freed memory kept for reuse while training on the CPU, and the bytes the process has allocated.

PyTorch's CPU allocator has no cache: every tensor comes from malloc, and glibc serves each request above
32 MB with a fresh ``mmap`` that the kernel faults in and zeroes page by page, and unmaps on free. A batched
training step allocates and frees a few hundred such tensors (up to ~1 GB each at 272x512), so much of it was
the kernel zeroing pages: 30.0 -> 19.7 s per step at 160x256 on 2 cores (``benchmarks/training.py``). Telling
glibc to serve large requests from its heap and never to trim it (``mallopt``) keeps freed memory reusable, as
the CUDA caching allocator does on a GPU: the resident set stays at the step's peak between steps instead of
being returned and faulted in again. The cost: nothing is returned, and the heap fragments, so it grows past
the step's peak (272x512, batch 6 on 24 GB: killed for memory, against a 15 GB peak without). Hence opt-in:
``fit --keep_freed_memory true``, for crops that leave room (the demo's 160x256 and smaller).

This is glibc's documented tuning interface (the same as ``MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=...`` in
the environment); there is no library wrapper for it, hence ``ctypes``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

# mallopt parameters (glibc malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_NEVER_TRIM = -1  # glibc takes the int as size_t: the largest threshold, never reached


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]


@functools.cache
def _glibc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        libc = ctypes.CDLL(name)
        libc.gnu_get_libc_version  # noqa: B018 - only glibc has it; other libcs ignore or lack mallopt's codes
    except (OSError, AttributeError):
        return None
    if hasattr(libc, "mallinfo2"):  # glibc >= 2.33
        libc.mallinfo2.restype = _MallInfo2
    return libc


def keep_freed_memory() -> bool:
    """Make glibc keep freed memory for reuse, for the rest of the process (see the module docstring).
    Returns whether it applied (False without glibc)."""
    libc = _glibc()
    if libc is None:
        return False
    return bool(libc.mallopt(_M_MMAP_MAX, 0)) and bool(libc.mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM))


def allocated_bytes() -> int | None:
    """Bytes malloc has handed out and not taken back (glibc ``mallinfo2``: heap plus mmapped chunks), or None
    without glibc >= 2.33. Unlike the resident set it drops when tensors are freed into a kept heap."""
    libc = _glibc()
    if libc is None or not hasattr(libc, "mallinfo2"):
        return None
    info = libc.mallinfo2()
    return int(info.uordblks + info.hblkhd)
