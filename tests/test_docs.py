"""The docs name only files that exist, and nothing outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
TOP = {p.name for p in ROOT.iterdir() if not p.name.startswith(".git")}
PACKAGE = ROOT / "src" / "hykey_lit"
# a path in backticks or a markdown link: at least one folder, then a name
TOKEN = re.compile(r"`([A-Za-z0-9_.\-/]+/[A-Za-z0-9_.\-]+/?)`|\]\(([A-Za-z0-9_.\-/]+)\)")
SOURCE = (".py", ".yaml", ".md", ".sh", ".ipynb", ".csv", ".npz", ".png", ".toml")


def named_paths(text: str) -> list[str]:
    """Paths of this repository that ``text`` names: under one of its top-level folders, or files of the
    package named from inside it (``metrics/threads.py``)."""
    found = []
    for match in TOKEN.finditer(text):
        token = (match.group(1) or match.group(2)).split("#")[0].rstrip("/")
        if token.startswith(("http", "~", "/", "..")) or "*" in token or "<" in token:
            continue
        first = token.split("/")[0]
        if first in TOP or (token.endswith(SOURCE) and (PACKAGE / first).is_dir()):
            found.append(token)
    return found


def exists(token: str, doc: Path) -> bool:
    return any((base / token).exists() for base in (ROOT, doc.parent, PACKAGE))


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_path_a_doc_names_exists(doc: Path) -> None:
    missing = [t for t in named_paths(doc.read_text()) if not exists(t, doc)]
    assert not missing, f"{doc.name} names paths that do not exist: {missing}"


def test_the_checker_finds_a_moved_file() -> None:
    text = "see `metrics/threads.py`, `models/conv3x3_grads.py` and [the spec](../shared/SPEC.md)"
    assert named_paths(text) == ["metrics/threads.py", "models/conv3x3_grads.py"]
    readme = ROOT / "README.md"
    assert exists("metrics/threads.py", readme) and not exists("models/conv3x3_grads.py", readme)


TEXT = {".py", ".md", ".yaml", ".yml", ".toml", ".sh", ".ipynb", ".cfg", ".txt", ".json", ".csv", ""}


def text_files() -> list[Path]:
    """Every text file git tracks (or would: not ignored), YAML, notebooks, scripts and CI files included."""
    import subprocess

    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split()
    return [ROOT / name for name in listed if Path(name).suffix in TEXT and (ROOT / name).is_file()
            and not name.startswith("tests/fuzz_corpus/")]


def test_nothing_cites_a_file_outside_the_repository() -> None:
    outside = re.compile(r"\.\./shared|SPEC\.md|\bSPEC Part\b")
    for path in text_files():
        if path == Path(__file__).resolve():
            continue
        hits = [i + 1 for i, line in enumerate(path.read_text().splitlines()) if outside.search(line)]
        assert not hits, f"{path.relative_to(ROOT)} cites a file outside the repository on lines {hits}"
