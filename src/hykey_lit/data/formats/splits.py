"""Split files (docs/protocol.md, "Splits"): this project's ``splits/{train,val,test}.yaml`` lists of scene
folder names, and the HyKey release's ``configs/test_set.yaml`` / ``configs/validation_set.yaml``
(``spectral: acquisition_folders: [...]``), where train is every other scene found in the root. A split may
also be named by the path of a split file of either form (``--split path/to/test_set.yaml``)."""

from __future__ import annotations

from pathlib import Path

import yaml

from .errors import SceneError

SPLITS = ("train", "val", "test")
# the release's split files, by split; its train split is every other discovered scene
RELEASE_SPLIT_FILES = {"test": "test_set.yaml", "val": "validation_set.yaml"}


def read_split(path: str | Path) -> list[str]:
    """A YAML list of scene names, a mapping with a ``scenes`` list, or the release's
    ``spectral: {acquisition_folders: [...]}``."""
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
        spectral = content.get("spectral")
        content = spectral.get("acquisition_folders") if isinstance(spectral, dict) else content.get("scenes")
    if not isinstance(content, list) or not all(isinstance(s, str) for s in content):
        raise SceneError(path, "expected a YAML list of scene folder names (or the release's spectral: "
                               "acquisition_folders: [...])")
    return content


def release_split_folder(root: str | Path, splits_dir: str | Path = "splits") -> Path | None:
    """The folder holding the release's split files, if the root's splits are in that form: ``splits_dir``
    itself, or the release's ``configs/`` where the default ``splits/`` does not exist."""
    root = Path(root)
    candidates = [root / splits_dir]
    if str(splits_dir) == "splits" and not (root / "splits").is_dir():
        candidates.append(root / "configs")
    for folder in candidates:
        if any((folder / name).is_file() for name in RELEASE_SPLIT_FILES.values()):
            return folder
    return None


def split_path(split: str) -> Path | None:
    """The split file that ``split`` names by its path (a ``.yaml``/``.yml`` name), or None for a split name."""
    path = Path(split)
    return path if path.suffix in (".yaml", ".yml") else None


def split_file(root: str | Path, split: str, splits_dir: str | Path = "splits") -> Path:
    """The file a split is read from (for messages): the release's where the root has its form."""
    given = split_path(split)
    if given is not None:
        return given
    release = release_split_folder(root, splits_dir)
    if release is not None:
        return release / RELEASE_SPLIT_FILES.get(split, RELEASE_SPLIT_FILES["test"])
    return Path(root) / splits_dir / f"{split}.yaml"


def read_splits(root: str | Path, splits_dir: str | Path = "splits",
                needed: str | tuple[str, ...] = SPLITS) -> dict[str, list[str]]:
    """The ``needed`` splits (each must exist) and any other of train/val/test there is; a scene in two
    splits is an error. In the release's form, train is every scene of the root in neither file."""
    needed = (needed,) if isinstance(needed, str) else tuple(needed)
    by_path = {s: read_split(path) for s in needed if (path := split_path(s)) is not None}
    if by_path:  # splits given as files: read as they are, beside the root's own where those are needed too
        named = tuple(s for s in needed if s not in by_path)
        return {**(read_splits(root, splits_dir, named) if named else {}), **by_path}
    release = release_split_folder(root, splits_dir)
    if release is not None:
        return _release_splits(Path(root), release, needed)
    folder = Path(root) / splits_dir
    names = list(dict.fromkeys([*needed, *(s for s in SPLITS if (folder / f"{s}.yaml").exists())]))
    splits = {name: read_split(folder / f"{name}.yaml") for name in names}
    _check_disjoint(splits, {name: folder / f"{name}.yaml" for name in names})
    return splits


def _release_splits(root: Path, folder: Path, needed: tuple[str, ...]) -> dict[str, list[str]]:
    from .scene import discover_scenes

    files = {split: folder / name for split, name in RELEASE_SPLIT_FILES.items()}
    # train needs both files (it is what they leave), as the release refuses to continue without either
    wanted = set(RELEASE_SPLIT_FILES) if "train" in needed else set(needed) & set(RELEASE_SPLIT_FILES)
    wanted |= {s for s, f in files.items() if f.is_file()}
    unknown = [s for s in needed if s not in SPLITS]
    if unknown:
        raise SceneError(folder, f"no split {unknown[0]!r} in the release's form (train, val, test)")
    splits = {split: read_split(files[split]) for split in sorted(wanted)}
    _check_disjoint(splits, files)
    if "train" in needed or "train" not in splits:
        held_out = {s for names in splits.values() for s in names}
        splits["train"] = [p.name for p in discover_scenes(root) if p.name not in held_out]
    return splits


def _check_disjoint(splits: dict[str, list[str]], files: dict[str, Path]) -> None:
    seen: dict[str, str] = {}
    for name, scenes in splits.items():
        for scene in scenes:
            if scene in seen:
                raise SceneError(files[name], f"scene {scene} is also in the {seen[scene]} split")
            seen[scene] = name

