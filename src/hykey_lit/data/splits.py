"""Split files: YAML lists of scene folder names (SPEC Part B 1.10, Part C 8)."""

from __future__ import annotations

from pathlib import Path

import yaml

from .errors import SceneError

SPLITS = ("train", "val", "test")


def read_split(path: str | Path) -> list[str]:
    """A YAML list of scene names (or a mapping with a ``scenes`` list)."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(path, "split file not found")
    try:
        content = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SceneError(path, f"unreadable ({exc.strerror or exc})") from exc
    except yaml.YAMLError as exc:
        raise SceneError(path, f"not valid YAML ({' '.join(str(exc).split())[:200]})") from exc
    if content is None:  # an empty file: an empty split
        return []
    if isinstance(content, dict):
        content = content.get("scenes")
    if not isinstance(content, list) or not all(isinstance(s, str) for s in content):
        raise SceneError(path, "expected a YAML list of scene folder names")
    return content


def read_splits(root: str | Path, splits_dir: str | Path = "splits",
                needed: str | tuple[str, ...] = SPLITS) -> dict[str, list[str]]:
    """``<root>/<splits_dir>/<split>.yaml`` for the ``needed`` splits (each must exist) and any other of
    train/val/test that exists; a scene in two splits is an error."""
    folder = Path(root) / splits_dir
    needed = (needed,) if isinstance(needed, str) else tuple(needed)
    names = list(dict.fromkeys([*needed, *(s for s in SPLITS if (folder / f"{s}.yaml").exists())]))
    splits = {name: read_split(folder / f"{name}.yaml") for name in names}
    seen: dict[str, str] = {}
    for name, scenes in splits.items():
        for scene in scenes:
            if scene in seen:
                raise SceneError(folder / f"{name}.yaml", f"scene {scene} is also in the {seen[scene]} split")
            seen[scene] = name
    return splits
