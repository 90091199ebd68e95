"""Freed memory kept for reuse on the CPU: a second large tensor reuses the first one's pages."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hykey_lit.training.cpu_memory import _glibc, allocated_bytes

# Run in a fresh interpreter: the setting is per process and would otherwise leak into the other tests.
PROBE = """
import resource, sys, torch
from hykey_lit.training.cpu_memory import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory()
def faults_of_a_fresh_tensor():
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    torch.empty(2**26).fill_(1.0)  # 256 MB, freed at once
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before
faults_of_a_fresh_tensor()
print(min(faults_of_a_fresh_tensor() for _ in range(3)))
"""

needs_glibc = pytest.mark.skipif(_glibc() is None, reason="glibc's malloc only")


def _faults(mode: str) -> int:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@needs_glibc
def test_kept_memory_is_reused_without_page_faults() -> None:
    pages = 2**28 // 4096
    assert _faults("system") > pages // 2  # glibc's default: every 256 MB tensor is faulted in afresh
    assert _faults("keep") < pages // 20


@needs_glibc
def test_allocated_bytes_follow_a_tensor() -> None:
    import torch

    before = allocated_bytes()
    assert before is not None
    x = torch.empty(2**24)  # 64 MB
    assert allocated_bytes() - before >= 2**26
    del x
    assert allocated_bytes() - before < 2**24
