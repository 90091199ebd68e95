"""Property-based fuzzing of every reader of a file that may come from anyone (``fuzzing.py`` holds the harness and
the budget). Each test mutates a valid file of one format, as bytes or as structure, and asserts the one
property: a result or a one-line refusal naming the file; no traceback, hang, write or process."""

from __future__ import annotations

import contextlib
import io
import shutil
import sqlite3
import tempfile
import zipfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import given
from hypothesis import strategies as st

from fuzzing import CORPUS, FUZZ, assert_data_only, json_like, mutated_bytes, mutated_text
from helpers import write_dataset
from hykey_lit.features import Features
from hykey_lit.models import HyKeyNet

SMALL = {"channels": (4, 8, 8), "dim": 8}


@pytest.fixture(autouse=True)
def _empty_working_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cwd = tmp_path / "fuzz-cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One valid input of each format."""
    root = tmp_path_factory.mktemp("seeds")
    data = write_dataset(root / "robotic", n_frames=4, h=16, w=24)
    net = HyKeyNet(**SMALL)
    from hykey_lit.checkpoints import network_spec

    ckpt = root / "fit.ckpt"
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network_spec": network_spec(net), "input": "hsi"}, "epoch": 1,
                "band_stats": {"lo": torch.zeros(16, dtype=torch.float64), "hi": torch.full((16,), 900.0,
                               dtype=torch.float64), "radiometric": False}}, ckpt)
    from hykey_lit.data import save_band_stats
    from hykey_lit.data.formats.calibration import stereo_from_extrinsics, write_stereo_calibration

    stats = root / "band_stats.npz"
    from hykey_lit.data import BandStats

    save_band_stats(stats, raw=BandStats(np.full(16, 10.0), np.full(16, 900.0)),
                    reflectance=BandStats(np.full(16, 0.0), np.full(16, 1.5)))
    stereo = root / "stereo_calibration.xml"
    k = np.array([[30.0, 0, 12], [0, 30, 8], [0, 0, 1]])
    write_stereo_calibration(stereo, stereo_from_extrinsics(np.eye(3), np.array([0.01, 0, 0]), k, k))
    return {"data": data, "checkpoint": ckpt, "band_stats": stats, "stereo": stereo, "root": root}


def _fresh_copy(src: Path) -> Path:
    """A copy of a seed file or folder in a folder of its own (one per example)."""
    folder = Path(tempfile.mkdtemp(prefix="fuzz-", dir=src.parent))
    target = folder / src.name
    (shutil.copytree if src.is_dir() else shutil.copy2)(src, target)
    return target


@pytest.fixture
def fresh() -> Iterator:
    made: list[Path] = []

    def copy(src: Path) -> Path:
        made.append(out := _fresh_copy(src))
        return out

    yield copy
    for path in made:
        shutil.rmtree(path.parent, ignore_errors=True)


# -- checkpoints -------------------------------------------------------------------------------------------
def _load_checkpoint(path: Path) -> None:
    from hykey_lit import load_detector
    from hykey_lit.checkpoints.rebuild import module_from_checkpoint
    from hykey_lit.training import HyKeyLitModule

    load_detector(path)
    module_from_checkpoint(HyKeyLitModule, path)


@FUZZ
@given(data=st.data())
def test_fuzz_checkpoint_bytes(seeds: dict, fresh, data: st.DataObject) -> None:
    path = fresh(seeds["checkpoint"])
    path.write_bytes(data.draw(mutated_bytes(seeds["checkpoint"].read_bytes())))
    assert_data_only(lambda: _load_checkpoint(path), path.parent)


def _zip_members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def _write_zip(path: Path, members: dict[str, bytes]) -> None:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as z:
        for name, content in members.items():
            z.writestr(name, content)
    path.write_bytes(buffer.getvalue())


@FUZZ
@given(data=st.data())
def test_fuzz_checkpoint_zip_members_and_pickle_opcodes(seeds: dict, fresh, data: st.DataObject) -> None:
    """One member of the checkpoint's zip (its pickle most often: opcodes) mutated, dropped or duplicated."""
    path = fresh(seeds["checkpoint"])
    members = _zip_members(seeds["checkpoint"])
    pickle_name = next(n for n in members if n.endswith("data.pkl"))
    name = data.draw(st.sampled_from([pickle_name, pickle_name, *members]))
    action = data.draw(st.sampled_from(["mutate", "mutate", "drop", "empty"]))
    if action == "mutate":
        members[name] = data.draw(mutated_bytes(members[name]))
    elif action == "drop":
        del members[name]
    else:
        members[name] = b""
    _write_zip(path, members)
    assert_data_only(lambda: _load_checkpoint(path), path.parent)


_DTYPES = [torch.float32, torch.float64, torch.float16, torch.int64, torch.uint8, torch.bool, torch.complex64]
tensors = st.builds(lambda shape, dtype: torch.zeros(shape, dtype=dtype),
                    st.lists(st.integers(0, 5), max_size=5).map(tuple), st.sampled_from(_DTYPES))
plain = st.recursive(json_like | tensors, lambda inner: st.lists(inner, max_size=3)
                     | st.dictionaries(st.text(max_size=8), inner, max_size=3), max_leaves=8)
class_paths = st.sampled_from(["hykey", "hykey_lit.HyKeyNet", "hykey_lit.models.HSAlikeNet", "hsspn", "os.system",
                               "builtins.eval", "torch.nn.Identity", "", "hykey_lit", ".", "a.b.c"]) | st.text(
    max_size=20)


@FUZZ
@given(data=st.data())
def test_fuzz_checkpoint_structure(seeds: dict, fresh, data: st.DataObject) -> None:
    """The checkpoint's dict with values replaced: tensors of other dtypes and shapes, other class paths and
    arguments, hyper-parameters and band stats of any plain type."""
    path = fresh(seeds["checkpoint"])
    ckpt = torch.load(seeds["checkpoint"], weights_only=True)
    state, hp = ckpt["state_dict"], ckpt["hyper_parameters"]
    spec = hp["network_spec"]
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(["tensor", "class_path", "init_args", "init_arg", "hyper", "band_stats",
                                           "state_dict", "top"]))
        if where == "tensor":
            state[data.draw(st.sampled_from(sorted(state)))] = data.draw(tensors | plain)
        elif where == "class_path":
            spec["class_path"] = data.draw(class_paths | plain)
        elif where == "init_args":
            spec["init_args"] = data.draw(plain)
        elif where == "init_arg" and isinstance(spec.get("init_args"), dict):
            name = data.draw(st.sampled_from(["channels", "dim", "bands", "radius", "top_k", "temperature",
                                              "implementation", "mask_min", "units_per_stage", "x"]))
            spec["init_args"][name] = data.draw(plain | st.lists(st.integers(-3, 40), max_size=4))
        elif where == "hyper":
            hp[data.draw(st.sampled_from(["input", "weights", "top_k", "lr", "network_spec", "pose_estimator"]))] = \
                data.draw(plain)
        elif where == "band_stats":
            ckpt["band_stats"] = data.draw(plain)
        elif where == "state_dict":
            ckpt["state_dict"] = data.draw(plain)
        else:
            ckpt["hyper_parameters"] = data.draw(plain)
    torch.save(ckpt, path)
    assert_data_only(lambda: _load_checkpoint(path), path.parent)


@pytest.fixture(scope="module")
def released_seed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from helpers import write_released_checkpoint

    return write_released_checkpoint(tmp_path_factory.mktemp("released") / "hykey.ckpt", HyKeyNet(**SMALL))


@FUZZ
@given(data=st.data())
def test_fuzz_released_checkpoint_structure(released_seed: Path, fresh, data: st.DataObject) -> None:
    """The release's layout: its widths, input channels and detection settings in ``hyper_parameters``, its
    weights under the release's names, each replaced by other values."""
    from hykey_lit.checkpoints.pickle_guard import guarded_load

    path = fresh(released_seed)
    ckpt = guarded_load(released_seed)
    hp, state = ckpt["hyper_parameters"], ckpt["state_dict"]
    for _ in range(data.draw(st.integers(1, 3))):
        if data.draw(st.booleans()):
            key = data.draw(st.sampled_from(["c1", "c2", "c3", "dim", "num_blocks", "input_channels", "radius",
                                             "temp_det", "top_k", "mask_min_avg", "mask_max_avg"]))
            hp[key] = data.draw(plain | st.integers(-3, 300) | st.floats(allow_nan=True))
        else:
            key = data.draw(st.sampled_from(sorted(state)))
            if data.draw(st.booleans()):
                state[key] = data.draw(tensors)
            else:
                del state[key]
    ckpt["hyper_parameters"].pop("lr_scheduler", None)  # a stand-in: torch.save cannot write it back
    torch.save(ckpt, path)
    assert_data_only(lambda: _load_checkpoint(path), path.parent)


# -- scenes: frames, references, calibration, poses, frame log, splits, band stats --------------------------------
def _scene_of(root: Path) -> Path:
    return sorted(root.glob("K1_*"))[0]


def _read_scene(root: Path) -> None:
    from hykey_lit.data import open_scene

    scene = open_scene(_scene_of(root))
    for i in range(len(scene)):
        scene.raw_cube(i)
        scene.cube(i)


_NPY_DTYPES = ["<u2", "<f4", "<f8", "|u1", "<i8", "|b1", "<c8", "<U3", "|O", "<M8[s]", ">u2"]


@st.composite
def npy_files(draw: st.DrawFn, seed: bytes) -> bytes:
    """A .npy file mutated in its bytes, or written anew with another dtype or shape, or with its header edited."""
    kind = draw(st.sampled_from(["bytes", "bytes", "array", "header"]))
    if kind == "bytes":
        return draw(mutated_bytes(seed))
    if kind == "array":
        shape = tuple(draw(st.lists(st.integers(0, 70), max_size=4)))
        dtype = draw(st.sampled_from([d for d in _NPY_DTYPES if d != "|O"]))
        buffer = io.BytesIO()
        np.save(buffer, np.zeros(shape, dtype=dtype))
        return buffer.getvalue()
    header_end = seed.index(b"\n") + 1
    header = seed[:header_end].decode("latin1")
    edit = draw(st.sampled_from(["descr", "shape", "order", "garbage"]))
    if edit == "descr":
        header = header.replace("'<u2'", repr(draw(st.sampled_from(_NPY_DTYPES))), 1)
    elif edit == "shape":
        shape = tuple(draw(st.lists(st.integers(-2, 10**6), max_size=4)))
        start = header.index("(")
        header = header[:start] + repr(shape) + header[header.index(")") + 1:]
    elif edit == "order":
        header = header.replace("False", "True", 1)
    else:
        header = header[:10] + draw(st.text(max_size=30)) + header[10:]
    return header.encode("latin1", errors="replace") + seed[header_end:]


@FUZZ
@given(data=st.data())
def test_fuzz_frames(seeds: dict, fresh, data: st.DataObject) -> None:
    root = fresh(seeds["data"])
    frame = data.draw(st.sampled_from(sorted((_scene_of(root) / "HSI").glob("*.npy"))))
    frame.write_bytes(data.draw(npy_files(frame.read_bytes())))
    assert_data_only(lambda: _read_scene(root), root)


@FUZZ
@given(data=st.data())
def test_fuzz_white_and_dark_references(seeds: dict, fresh, data: st.DataObject) -> None:
    root = fresh(seeds["data"])
    reference = data.draw(st.sampled_from(sorted(_scene_of(root).glob("*_ref.npy"))))
    reference.write_bytes(data.draw(npy_files(reference.read_bytes())))

    def read() -> None:
        from hykey_lit.data import open_scene

        open_scene(_scene_of(root), radiometric=True, band_stats=seeds["band_stats"]).cube(0)

    assert_data_only(read, root)


def _text_case(root: Path, relative: str, data: st.DataObject) -> None:
    file = root / relative if "*" not in relative else sorted(root.glob(relative))[0]
    file.write_text(data.draw(mutated_text(file.read_text())), encoding="utf-8", errors="replace")


@pytest.mark.parametrize("relative", ["calibration/HSI/calibration_data.xml", "K1_*/hsi_poses.csv"],
                         ids=["calibration_data.xml", "hsi_poses.csv"])
@FUZZ
@given(data=st.data())
def test_fuzz_scene_text_files(relative: str, seeds: dict, fresh, data: st.DataObject) -> None:
    """The OpenCV FileStorage calibration and the pose CSV, mutated as text, read by ``open_scene``."""
    root = fresh(seeds["data"])
    _text_case(root, relative, data)
    assert_data_only(lambda: _read_scene(root), root)


@FUZZ
@given(data=st.data())
def test_fuzz_stereo_calibration_xml(seeds: dict, fresh, data: st.DataObject) -> None:
    from hykey_lit.data.formats.calibration import read_stereo_calibration

    path = fresh(seeds["stereo"])
    path.write_text(data.draw(mutated_text(path.read_text())), encoding="utf-8", errors="replace")
    assert_data_only(lambda: read_stereo_calibration(path), path.parent)


@FUZZ
@given(data=st.data())
def test_fuzz_frame_log_csv(seeds: dict, fresh, data: st.DataObject) -> None:
    root = fresh(seeds["data"])
    _text_case(root, "K1_*/frame_log.csv", data)

    def read() -> None:
        from hykey_lit.data import open_scene

        open_scene(_scene_of(root), radiometric=True, band_stats=seeds["band_stats"]).cube(0)

    assert_data_only(read, root)


@FUZZ
@given(data=st.data())
def test_fuzz_split_yaml(seeds: dict, fresh, data: st.DataObject) -> None:
    from hykey_lit.data import HyKeyDataModule, read_splits

    root = fresh(seeds["data"])
    split = root / "splits" / data.draw(st.sampled_from(["train.yaml", "val.yaml", "test.yaml"]))
    if data.draw(st.booleans()):
        split.write_text(yaml.safe_dump(data.draw(json_like)))
    else:
        split.write_text(data.draw(mutated_text(split.read_text())), encoding="utf-8", errors="replace")

    def read() -> None:
        read_splits(root)
        HyKeyDataModule(robotic_root=str(root), num_workers=0).dataset("robotic", split.stem)

    assert_data_only(read, root)


@FUZZ
@given(data=st.data())
def test_fuzz_band_stats_npz(seeds: dict, fresh, data: st.DataObject) -> None:
    from hykey_lit.data import load_band_stats

    path = fresh(seeds["band_stats"])
    if data.draw(st.booleans()):
        path.write_bytes(data.draw(mutated_bytes(path.read_bytes())))
    else:
        keys = st.sampled_from(["spectral_raw_lo", "spectral_raw_hi", "spectral_reflectance_lo", "meta", "x"])
        arrays = data.draw(st.dictionaries(keys, st.builds(
            lambda shape, dtype, fill: np.full(shape, fill).astype(dtype),
            st.lists(st.integers(0, 17), max_size=2).map(tuple), st.sampled_from(["<f8", "<f4", "<i4", "|b1", "<U4"]),
            st.floats(allow_nan=True) | st.integers(-5, 1000)), max_size=4))
        np.savez(path, **arrays)
    assert_data_only(lambda: (load_band_stats(path), load_band_stats(path, radiometric=True)), path.parent)


# -- the converter's inputs: ENVI, PNG band folders -------------------------------------------------------------
@pytest.fixture(scope="module")
def convert_seeds(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    import cv2

    pytest.importorskip("spectral")
    import spectral.io.envi as envi

    root = tmp_path_factory.mktemp("convert")
    cube = (np.random.default_rng(0).random((12, 10, 16)) * 900).astype(np.uint16)
    envi.save_image(str(root / "cube.hdr"), cube, metadata={"wavelength": [str(w) for w in range(460, 620, 10)]},
                    force=True)
    bands = root / "bands"
    bands.mkdir()
    for i, w in enumerate(range(460, 620, 10)):
        cv2.imwrite(str(bands / f"band_{w}nm.png"), cube[..., i])
    return {"envi": root, "bands": bands}


@FUZZ
@given(data=st.data())
def test_fuzz_envi_header_and_data(convert_seeds: dict, fresh, data: st.DataObject) -> None:
    from hykey_lit.convert.readers import read_cube

    folder = fresh(convert_seeds["envi"])
    name = data.draw(st.sampled_from(["cube.hdr", "cube.hdr", "cube.img"]))
    target = folder / name if (folder / name).exists() else next(p for p in folder.iterdir() if p.suffix != ".hdr")
    if target.suffix == ".hdr":
        target.write_text(data.draw(mutated_text(target.read_text())), encoding="utf-8", errors="replace")
    else:
        target.write_bytes(data.draw(mutated_bytes(target.read_bytes())))
    assert_data_only(lambda: read_cube(folder / "cube.hdr"), folder)


@FUZZ
@given(data=st.data())
def test_fuzz_png_band_folders(convert_seeds: dict, fresh, data: st.DataObject) -> None:
    import cv2

    from hykey_lit.convert.readers import read_cube

    folder = fresh(convert_seeds["bands"])
    band = data.draw(st.sampled_from(sorted(folder.glob("*.png"))))
    action = data.draw(st.sampled_from(["bytes", "bytes", "size", "depth", "drop", "rename"]))
    if action == "bytes":
        band.write_bytes(data.draw(mutated_bytes(band.read_bytes())))
    elif action == "size":
        cv2.imwrite(str(band), np.zeros((data.draw(st.integers(1, 20)), data.draw(st.integers(1, 20))), np.uint16))
    elif action == "depth":
        cv2.imwrite(str(band), np.zeros((12, 10, 3), np.uint8))
    elif action == "drop":
        band.unlink()
    else:
        band.rename(band.with_name(data.draw(st.text(min_size=1, max_size=8).filter(
            lambda s: "/" not in s and "\x00" not in s and s not in (".", ".."))) + ".png"))
    assert_data_only(lambda: read_cube(folder), folder)


# -- sweeps: sweep files and study databases ---------------------------------------------------------------------
_SWEEP_KEYS = ["name", "kind", "base", "metric", "direction", "storage", "runs_dir", "grid", "search", "fixed",
               "scales", "replicates", "budget", "start_from", "sampler", "pruner", "heartbeat", "report",
               "compare_to", "max_retry", "sampler_seed"]


@pytest.fixture(scope="module")
def sweep_seed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sweep")
    spec = {"name": "fuzz", "kind": "ablation", "base": "tiny", "metric": "val/score",
            "storage": f"sqlite:///{root / 'study.db'}", "runs_dir": str(root / "runs"), "replicates": 2,
            "grid": [{"name": "a", "set": {"model.weights": {"rp": 0.0}}},
                     {"name": "b", "set": {"model.weights": {"epi": 0.0}}}]}
    (root / "sweep.yaml").write_text(yaml.safe_dump(spec))
    from hykey_lit.sweep import enqueue_grid, load_spec, open_study

    loaded = load_spec(root / "sweep.yaml")
    study = open_study(loaded)
    enqueue_grid(study, loaded)
    trial = study.ask()
    trial.set_user_attr("test", {"planar/rep_auc": 0.5})
    study.tell(trial, 0.5)
    return root


@FUZZ
@given(data=st.data())
def test_fuzz_sweep_files(sweep_seed: Path, fresh, data: st.DataObject) -> None:
    from hykey_lit.sweep import load_spec

    folder = fresh(sweep_seed)
    path = folder / "sweep.yaml"
    spec = yaml.safe_load(path.read_text())
    if data.draw(st.booleans()):
        for _ in range(data.draw(st.integers(1, 3))):
            spec[data.draw(st.sampled_from(_SWEEP_KEYS))] = data.draw(json_like)
        spec["storage"] = f"sqlite:///{folder / 'study.db'}"
        path.write_text(yaml.safe_dump(spec))
    else:
        path.write_text(data.draw(mutated_text(path.read_text())).replace(str(sweep_seed), str(folder)),
                        encoding="utf-8", errors="replace")
    assert_data_only(lambda: load_spec(path), folder)


@FUZZ
@given(data=st.data())
def test_fuzz_study_databases(sweep_seed: Path, fresh, data: st.DataObject) -> None:
    """A study database mutated in its bytes or in its rows (the JSON Optuna stores) is read by ``status`` and
    ``report`` as data."""
    from hykey_lit.commands.sweep import main as sweep_main

    folder = fresh(sweep_seed)
    spec = yaml.safe_load((folder / "sweep.yaml").read_text())
    spec["storage"], spec["runs_dir"] = f"sqlite:///{folder / 'study.db'}", str(folder / "runs")
    (folder / "sweep.yaml").write_text(yaml.safe_dump(spec))
    db = folder / "study.db"
    if data.draw(st.booleans()):
        db.write_bytes(data.draw(mutated_bytes(db.read_bytes())))
    else:
        with sqlite3.connect(db) as connection:
            table, column = data.draw(st.sampled_from([
                ("trial_user_attributes", "value_json"), ("trial_system_attributes", "value_json"),
                ("study_user_attributes", "value_json"), ("trial_params", "distribution_json"),
                ("trial_params", "param_value"), ("trial_values", "value"), ("trials", "state")]))
            value = data.draw(st.text(max_size=30) | json_like.map(lambda v: __import__("json").dumps(v)))
            connection.execute(f"UPDATE {table} SET {column} = ?", (value,))
    before = sorted(p.name for p in folder.iterdir())
    # report writes its table: into a folder of the fuzz run's own, beside the input
    out = Path(tempfile.mkdtemp(prefix="report-", dir=folder.parent))
    try:
        assert_data_only(lambda: (sweep_main(["status", str(folder / "sweep.yaml")]),
                                  sweep_main(["report", str(folder / "sweep.yaml"), "--out", str(out),
                                              "--no-wandb"])), folder, names=(str(folder), "study"),
                         may_change=("study.db",))  # sweep's own storage: an empty file gets its tables
    finally:
        shutil.rmtree(out, ignore_errors=True)
    assert sorted(p.name for p in folder.iterdir() if not p.name.startswith("study.db-")) == before


# -- the prediction cache --------------------------------------------------------------------------------------
@FUZZ
@given(data=st.data())
def test_fuzz_prediction_cache(tmp_path: Path, data: st.DataObject) -> None:
    from hykey_lit.evaluation.prediction_cache import UnusableCache, load_predictions, save_predictions

    rng = np.random.default_rng(0)
    records = [{"source": "robotic", "scene": "K1", "frame0": 3, "frame2": 5, "size": (16, 24),
                "H_01": np.eye(3), "K0": np.eye(3), "K2": np.eye(3), "R_02": np.eye(3), "t_02": np.ones(3),
                "pred": [Features(rng.random((6, 2)), rng.random((6, 8)).astype(np.float32),
                                  rng.random(6).astype(np.float32), (16, 24)) for _ in range(3)]}]
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    path = save_predictions(folder / "c.npz", records)
    path.write_bytes(data.draw(mutated_bytes(path.read_bytes())))

    def read() -> None:
        with contextlib.suppress(UnusableCache):  # evaluate computes the predictions again
            load_predictions(path)

    assert_data_only(read, folder)


# -- the inputs that once failed, kept ---------------------------------------------------------------------------
@FUZZ
@given(data=st.data())
def test_fuzz_per_pair_files(tmp_path: Path, data: st.DataObject) -> None:
    """``test_pairs.csv`` of a run folder (read by the sweeps' report) and ``planar.csv`` / ``pose.csv`` of an
    evaluate folder (read by ``--compare``), mutated as text, through the reader and the intervals over them."""
    from hykey_lit.metrics.intervals import runs_interval
    from hykey_lit.metrics.pair_files import pair_values, read_pair_file

    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    name = data.draw(st.sampled_from(["test_pairs.csv", "planar.csv", "pose.csv"]))
    planar = ",".join(f"{m}@{t}" for m in ("rep", "ms", "mma", "mha") for t in (1, 3, 5, 10, 20))
    rows = ["kind,source,scene,frame0,frame2," + planar + ",error_deg",
            "planar,,s1,3,," + ",".join(["0.5"] * 20) + ",", "pose,,s1,3,6," + ",".join([""] * 20) + ",4.5"]
    path = folder / name
    path.write_text(data.draw(mutated_text("\n".join(rows) + "\n")), encoding="utf-8", errors="replace")

    def read() -> None:
        table = read_pair_file(path)
        for key in ("planar/mma_auc", "planar/rep@3", "pose/maa@10"):
            runs_interval([pair_values(table, key)])

    assert_data_only(read, folder)


def _corpus() -> list[Path]:
    return sorted(p for p in CORPUS.glob("*/*") if p.is_file() and p.suffix != ".md")


@pytest.mark.parametrize("case", _corpus(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_inputs_that_once_failed(case: Path, seeds: dict, sweep_seed: Path, fresh) -> None:
    """Each file of ``fuzz_corpus/<reader>/`` takes the place of that reader's seed (a ``study_sql`` file is a
    statement run on the seed study) and is read again under the same property."""
    from hykey_lit.commands.sweep import main as sweep_main
    from hykey_lit.data import load_band_stats
    from hykey_lit.sweep import load_spec

    reader = case.parent.name
    if reader == "checkpoint":
        path = fresh(seeds["checkpoint"])
        shutil.copy(case, path)
        assert_data_only(lambda: _load_checkpoint(path), path.parent)
    elif reader == "frame":
        root = fresh(seeds["data"])
        shutil.copy(case, sorted((_scene_of(root) / "HSI").glob("*.npy"))[0])
        assert_data_only(lambda: _read_scene(root), root)
    elif reader == "band_stats":
        path = fresh(seeds["band_stats"])
        shutil.copy(case, path)
        assert_data_only(lambda: load_band_stats(path), path.parent)
    elif reader == "sweep_file":
        path = fresh(case)
        assert_data_only(lambda: load_spec(path), path.parent)
    elif reader == "study_sql":
        folder = fresh(sweep_seed)
        spec = yaml.safe_load((folder / "sweep.yaml").read_text())
        spec["storage"] = f"sqlite:///{folder / 'study.db'}"
        (folder / "sweep.yaml").write_text(yaml.safe_dump(spec))
        with sqlite3.connect(folder / "study.db") as connection:
            connection.execute(case.read_text())
        assert_data_only(lambda: sweep_main(["status", str(folder / "sweep.yaml")]), folder,
                         names=(str(folder), "study"), may_change=("study.db",))
    elif reader == "prediction_cache":
        from hykey_lit.evaluation.prediction_cache import UnusableCache, load_predictions

        path = fresh(case)

        def read() -> None:
            with contextlib.suppress(UnusableCache):
                load_predictions(path)

        assert_data_only(read, path.parent)
    else:
        raise AssertionError(f"{case}: no reader named {reader}")
