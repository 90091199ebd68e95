"""The harness of the readers' fuzz tests: byte and text mutations, and the one property every reader keeps.

The property (``assert_data_only``): reading any input ends in a result or in a refusal of this project's
(the one-line message ``hykey_lit.cli`` prints, naming a file of the input), never in another exception (a
traceback), a hang past ``BOUND_S``, a write anywhere, or a process started.

Budget: ``HYKEY_FUZZ_EXAMPLES`` inputs per reader (default 100, the CI run); ``HYKEY_FUZZ_EXAMPLES=1500`` for a
nightly run. Hypothesis is derandomised (the same inputs on every run) and keeps no example database.
"""

from __future__ import annotations

import os
import signal
import subprocess
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from hykey_lit.cli import refusal

EXAMPLES = int(os.environ.get("HYKEY_FUZZ_EXAMPLES", "100"))
BOUND_S = 30  # one input read past this is a hang
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, database=None, deadline=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                       HealthCheck.data_too_large])
CORPUS = Path(__file__).resolve().parent / "fuzz_corpus"


# -- mutations --------------------------------------------------------------------------------------------------
@st.composite
def mutated_bytes(draw: st.DrawFn, seed: bytes) -> bytes:
    """``seed`` with one to four edits: bytes flipped or overwritten, a slice cut, random bytes put in, or the
    file cut short (the first edits land in the first 512 bytes half the time: headers are where formats break)."""
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 4))):
        n = len(data)
        head = draw(st.booleans())
        pos = draw(st.integers(0, max(0, min(n, 512) - 1 if head else n - 1))) if n else 0
        kind = draw(st.sampled_from(["flip", "overwrite", "cut", "insert", "truncate"]))
        if kind == "flip" and n:
            data[pos] ^= 1 << draw(st.integers(0, 7))
        elif kind == "overwrite" and n:
            chunk = draw(st.binary(min_size=1, max_size=16))
            data[pos:pos + len(chunk)] = chunk
        elif kind == "cut" and n:
            del data[pos:pos + draw(st.integers(1, 64))]
        elif kind == "insert":
            data[pos:pos] = draw(st.binary(min_size=1, max_size=64))
        else:
            del data[pos:]
    return bytes(data)


_ODD_TOKENS = ["nan", "inf", "-inf", "1e400", "-1", "0", "", "abc", "1,2", "\x00", "9" * 30, "-0.0", "[1, 2]",
               "{a: 1}", "null", "true", "\"", "'", "\\", "\n", ",", ";", "é", "%YAML:1.0", "<", ">"]


@st.composite
def mutated_text(draw: st.DrawFn, seed: str) -> str:
    """``seed`` with tokens (numbers, words, separators) swapped for odd ones, or with its bytes mutated."""
    if draw(st.booleans()):
        return draw(mutated_bytes(seed.encode())).decode("utf-8", errors="replace")
    import re

    tokens = re.split(r"(\s+|[,;:<>/=\[\]{}])", seed)
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.integers(0, max(0, len(tokens) - 1)))
        tokens[i] = draw(st.sampled_from(_ODD_TOKENS) | st.text(max_size=8))
    return "".join(tokens)


json_like = st.recursive(
    st.none() | st.booleans() | st.integers(-2**40, 2**40) | st.floats(allow_nan=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12)


# -- the property ---------------------------------------------------------------------------------------------
class Hang(Exception):
    pass


@contextmanager
def _bounded(seconds: int) -> Iterator[None]:
    def stop(*_: Any) -> None:
        raise Hang(f"no answer within {seconds} s")

    previous = signal.signal(signal.SIGALRM, stop)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@contextmanager
def _no_processes() -> Iterator[list[str]]:
    """Any process a reader starts is recorded and refused."""
    started: list[str] = []

    def refuse(name: str) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            started.append(f"{name}{args[:2]!r}")
            raise AssertionError(f"a reader started a process: {name}")
        return call

    saved = {name: getattr(os, name) for name in ("system", "execv", "execve", "execvp", "posix_spawn", "popen")
             if hasattr(os, name)}
    popen = subprocess.Popen.__init__
    try:
        for name in saved:
            setattr(os, name, refuse(f"os.{name}"))
        subprocess.Popen.__init__ = refuse("subprocess.Popen")  # type: ignore[method-assign]
        yield started
    finally:
        for name, fn in saved.items():
            setattr(os, name, fn)
        subprocess.Popen.__init__ = popen  # type: ignore[method-assign]


def _tree(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")
            if p.is_file() and not p.is_symlink()}


def assert_data_only(read: Callable[[], Any], folder: Path, names: tuple[str, ...] = (),
                     may_change: tuple[str, ...] = ()) -> str:
    """Run ``read()`` on inputs under ``folder``; returns ``"ok"`` or the refusal's line. ``names``: words of
    which the refusal must hold one (default: any path under ``folder``, or the name of a file in it);
    ``may_change``: files of ``folder`` the reader may write (a study's own storage)."""
    def tree() -> dict[str, tuple[int, int]]:
        return {k: v for k, v in _tree(folder).items() if k not in may_change}

    before, cwd = tree(), Path.cwd()
    here = _tree(cwd) if cwd.name == "fuzz-cwd" else None  # the tests run readers from an empty folder
    outcome = "ok"
    with _no_processes() as started:
        try:
            with _bounded(BOUND_S):
                read()
        except Hang as err:
            raise AssertionError(f"hang: {err}") from None
        except Exception as err:  # noqa: BLE001 - the property is about every exception
            line = refusal(err)
            if line is None:
                raise AssertionError("a traceback, not a refusal:\n" + "".join(traceback.format_exception(err))) \
                    from None
            wanted = [" ".join(w.split()) for w in names or (str(folder), *(p.name for p in folder.rglob("*")))]
            assert any(w in line for w in wanted), f"the refusal names no file of the input: {line}"
            outcome = line
    assert not started, started
    assert tree() == before, "a reader wrote into its input folder"
    assert Path.cwd() == cwd and (here is None or _tree(cwd) == here), "a reader wrote into the working folder"
    return outcome
