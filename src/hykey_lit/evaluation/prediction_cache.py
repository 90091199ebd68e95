"""The prediction cache of ``evaluate`` as data: one ``.npz`` of plain arrays, read with ``allow_pickle=False``.

A cache folder is easily shared or copied, so reading one must not be able to run anything: no pickle, no
object arrays. The scalars of each record (source, scene, frame ids, image size) are one JSON text array; the
arrays are named ``r<i>.<field>`` and ``r<i>.pred<j>.<keypoints|descriptors>``. Every array is checked for
dtype and shape when read; a file that fails any check is ``UnusableCache`` (``evaluate`` computes the
predictions again), never a crash or a wrong-shaped record.
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_write
from ..data.formats.errors import NPY_ERRORS
from ..features import Features

FORMAT = "hykey_lit-predictions-1"
_POSE_ARRAYS = {"K0": (3, 3), "K2": (3, 3), "R_02": (3, 3)}  # t_02 is (3,) or (3, 1)
_MAX_META_BYTES = 64 << 20


class UnusableCache(ValueError):
    """The file is not a prediction cache this version wrote and can read back; the message says why."""


def save_predictions(path: Path, records: list[dict[str, Any]]) -> Path:
    """Write ``records`` (``benchmark.export_predictions``'s) atomically to ``path``."""
    arrays: dict[str, np.ndarray] = {}
    meta: list[dict[str, Any]] = []
    for i, rec in enumerate(records):
        scalars = {k: rec[k] for k in ("source", "scene", "frame0", "frame2") if k in rec}
        scalars["size"] = [int(s) for s in rec["size"]]
        scalars["views"] = len(rec["pred"])
        meta.append(scalars)
        arrays[f"r{i}.H_01"] = np.asarray(rec["H_01"], np.float64)
        for key in _POSE_ARRAYS.keys() | {"t_02"}:
            if key in rec:
                arrays[f"r{i}.{key}"] = np.asarray(rec[key], np.float64)
        for j, found in enumerate(rec["pred"]):
            arrays[f"r{i}.pred{j}.keypoints"] = np.asarray(found.keypoints)
            arrays[f"r{i}.pred{j}.descriptors"] = np.asarray(found.descriptors)
            if found.scores is not None:
                arrays[f"r{i}.pred{j}.scores"] = np.asarray(found.scores)
    arrays["meta"] = np.array(json.dumps({"format": FORMAT, "records": meta}))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return atomic_write(path, lambda f: f.write(buffer.getbuffer()))


def load_predictions(path: Path) -> list[dict[str, Any]]:
    """The records of a cache file; ``UnusableCache`` for anything this module did not write."""
    try:
        archive = np.load(path, allow_pickle=False)
        if not isinstance(archive, np.lib.npyio.NpzFile):
            raise UnusableCache("one array, not an .npz archive of arrays")
        with archive:
            names = set(archive.files)
            meta = _meta(archive, names)
            return [_record(archive, names, i, scalars) for i, scalars in enumerate(meta)]
    except UnusableCache:
        raise
    except (*NPY_ERRORS, KeyError, zipfile.BadZipFile, zipfile.LargeZipFile) as err:
        first = " ".join(str(err).split())[:160]
        raise UnusableCache(f"not a readable .npz of plain arrays ({type(err).__name__}: {first})") from None


def _meta(archive: Any, names: set[str]) -> list[dict[str, Any]]:
    if "meta" not in names:
        raise UnusableCache("no meta array")
    raw = archive["meta"]
    if raw.dtype.kind != "U" or raw.shape != () or raw.nbytes > _MAX_META_BYTES:
        raise UnusableCache("meta is not one text")
    try:
        meta = json.loads(str(raw))
    except json.JSONDecodeError as err:
        raise UnusableCache(f"meta is not JSON ({err.msg})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(meta.get("records"), list):
        raise UnusableCache(f"meta names no {FORMAT} records")
    return meta["records"]


def _array(archive: Any, names: set[str], name: str, kinds: str, shape: tuple[int | None, ...]) -> np.ndarray:
    if name not in names:
        raise UnusableCache(f"no array {name}")
    value = archive[name]
    if value.dtype.kind not in kinds or value.ndim != len(shape) or any(
            want is not None and got != want for got, want in zip(value.shape, shape)):
        raise UnusableCache(f"{name}: {value.dtype} {value.shape}, expected kind {kinds} shape {shape}")
    if value.dtype.kind == "f" and not np.isfinite(value).all():
        raise UnusableCache(f"{name}: values that are not finite")
    return value


def _record(archive: Any, names: set[str], i: int, scalars: Any) -> dict[str, Any]:
    if not isinstance(scalars, dict):
        raise UnusableCache(f"record {i} is not a mapping")
    text = {k: scalars.get(k) for k in ("source", "scene")}
    size, views = scalars.get("size"), scalars.get("views")
    if not all(isinstance(v, str) for v in text.values()) or not _ints(scalars.get("frame0")) or not (
            isinstance(size, list) and len(size) == 2 and all(_ints(s) and s > 0 for s in size)) or views not in (2, 3):
        raise UnusableCache(f"record {i}: source, scene, frame0, size or views missing or of the wrong type")
    rec: dict[str, Any] = {**text, "frame0": scalars["frame0"], "size": tuple(size),
                           "H_01": _array(archive, names, f"r{i}.H_01", "f", (3, 3))}
    if views == 3:
        if not _ints(scalars.get("frame2")):
            raise UnusableCache(f"record {i}: a real pair without frame2")
        rec["frame2"] = scalars["frame2"]
        for key, shape in _POSE_ARRAYS.items():
            rec[key] = _array(archive, names, f"r{i}.{key}", "f", shape)
        t = archive[f"r{i}.t_02"] if f"r{i}.t_02" in names else None
        if t is None or t.dtype.kind != "f" or t.size != 3 or t.ndim > 2 or not np.isfinite(t).all():
            raise UnusableCache(f"r{i}.t_02: missing or not 3 finite numbers")
        rec["t_02"] = t
    pred = []
    for j in range(views):
        points = _array(archive, names, f"r{i}.pred{j}.keypoints", "f", (None, 2))
        desc = _array(archive, names, f"r{i}.pred{j}.descriptors", "fu", (len(points), None))
        scores = _array(archive, names, f"r{i}.pred{j}.scores", "f", (len(points),)) \
            if f"r{i}.pred{j}.scores" in names else None
        pred.append(Features(points, desc, scores, rec["size"]))
    rec["pred"] = pred
    return rec


def _ints(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
