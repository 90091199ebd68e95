"""CPU memory settings: freed memory kept for reuse, huge pages for large tensors, malloc's allocated bytes."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from hykey_lit.cpu_backend.cpu_memory import _glibc, allocated_bytes

# Run in fresh interpreters: both settings are per process and would otherwise leak into the other tests.
PROBE = """
import resource, sys
if sys.argv[1] == "torch-first":  # torch imported first, as most scripts do: fine while no tensor exists yet
    import torch
    import hykey_lit
else:
    import hykey_lit
    import torch
from hykey_lit.cpu_backend.cpu_memory import keep_freed_memory
if sys.argv[2] == "keep":
    assert keep_freed_memory()
def faults_of_a_fresh_tensor():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    torch.empty(2**26).fill_(1.0)  # 256 MB, freed at once
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
faults_of_a_fresh_tensor()
# the best of 8: with kept memory the first few reuses can still fault (seen: 1-4 in a row, while small Python
# objects settle into the freed chunk), then none; glibc's default faults on every one (a fresh mmap each time)
print(min(faults_of_a_fresh_tensor() for _ in range(8)))
"""
PAGES = 2**28 // 4096  # 4 KB pages of the 256 MB tensor

needs_glibc = pytest.mark.skipif(_glibc() is None, reason="glibc's malloc only")


def _thp_mode() -> str | None:
    path = Path("/sys/kernel/mm/transparent_hugepage/enabled")
    match = re.search(r"\[(\w+)\]", path.read_text()) if path.exists() else None
    return match.group(1) if match else None


def _faults(memory: str, order: str = "hykey-first", huge_pages: str | None = None) -> int:
    env = dict(os.environ)
    env.pop("THP_MEM_ALLOC_ENABLE", None)
    if huge_pages is not None:
        env["THP_MEM_ALLOC_ENABLE"] = huge_pages
    out = subprocess.run([sys.executable, "-c", PROBE, order, memory], capture_output=True, text=True, check=True,
                         env=env)
    return int(out.stdout.split()[-1])


@needs_glibc
@pytest.mark.slow  # a subprocess that faults in gigabytes: the full lane
@pytest.mark.skipif(_thp_mode() != "madvise", reason="small pages must be the kernel's default")
def test_kept_memory_is_reused_without_page_faults() -> None:
    assert _faults("system", huge_pages="0") > PAGES // 2  # glibc's default: faulted in afresh, page by page
    assert _faults("keep", huge_pages="0") < PAGES // 20


@pytest.mark.slow  # a subprocess that faults in gigabytes: the full lane
@pytest.mark.skipif(_thp_mode() not in ("madvise", "always"), reason="the kernel offers no transparent huge pages")
def test_importing_hykey_lit_backs_large_tensors_with_huge_pages() -> None:
    assert _faults("system", "hykey-first") < PAGES // 20  # 2 MB pages: 1/512 of the faults
    assert _faults("system", "torch-first") < PAGES // 20
    if _thp_mode() == "madvise":  # the opt-out is honoured (with "always" the kernel uses huge pages anyway)
        assert _faults("system", "hykey-first", huge_pages="0") > PAGES // 2


@needs_glibc
def test_allocated_bytes_follow_a_tensor() -> None:
    import torch

    before = allocated_bytes()
    assert before is not None
    x = torch.empty(2**24)  # 64 MB
    assert allocated_bytes() - before >= 2**26
    del x
    assert allocated_bytes() - before < 2**24
