"""Every refusal is one line from every command: exit status 2, the file or key named, no traceback
(``hykey_lit.cli.run_command``, the boundary each ``python -m hykey_lit.<command>`` runs inside)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from helpers import write_dataset
from hykey_lit.cli import run_command


def _refusal(main: Callable[[list[str]], object], argv: list[str], capsys: pytest.CaptureFixture,
             monkeypatch: pytest.MonkeyPatch) -> str:
    """Run ``main(argv)`` inside the boundary; the one line it printed (asserting status 2)."""
    monkeypatch.setattr(sys, "argv", ["prog", *argv])
    with pytest.raises(SystemExit) as stop:
        run_command(lambda: main(argv))
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2, err
    lines = [line for line in err if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in "\n".join(err), err
    return lines[0]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = write_dataset(tmp_path_factory.mktemp("refusals") / "robotic")
    return root


@pytest.fixture(scope="module")
def nan_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = write_dataset(tmp_path_factory.mktemp("nan") / "robotic")
    frame = sorted(root.glob("K3_*"))[0] / "HSI" / "00000003.npy"
    mosaic = np.load(frame).astype(np.float32)
    mosaic[5, 7] = np.nan
    np.save(frame, mosaic)
    return root


def _fit(data: Path, runs: Path, *extra: str) -> list[str]:
    return ["--config", "tiny", "--runs_dir", str(runs), "--wandb.enabled", "false", "--data.robotic_root",
            str(data), "--data.partner_stride", "1", "--data.eval_partner_offset", "1", *extra]


FIT_CASES = {
    "NaN frame": (None, r"error: K3_\S+/HSI/00000003.npy: 1 NaN or infinite values"),
    "missing data root": (("--data.robotic_root", "/nonexistent/robotic"),
                          r"error: /nonexistent/robotic: the robotic dataset root is not a folder"),
    "missing band stats": (("--data.band_stats", "/nonexistent.npz"),
                           r"error: /nonexistent.npz: unreadable band stats"),
    "negative epochs": (("--trainer.max_epochs", "-5"), r"error: .*max_epochs"),
    "negative top k": (("--checkpoint.save_top_k", "-5"), r"error: .*save_top_k"),
    "run name outside runs_dir": (("--run_name", "../victim", "--overwrite", "true"),
                                  r"error: run_name: '../victim' is not a folder name inside runs_dir"),
}


@pytest.mark.parametrize("case", list(FIT_CASES))
def test_fit_refusals_are_one_line(case: str, data: Path, nan_data: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.fit import main

    extra, pattern = FIT_CASES[case]
    root = nan_data if extra is None else data
    (tmp_path / "victim").mkdir()
    (tmp_path / "victim" / "keep.txt").write_text("not a run")
    line = _refusal(main, _fit(root, tmp_path / "runs", *(extra or ())), capsys, monkeypatch)
    assert __import__("re").search(pattern, line), line
    assert (tmp_path / "victim" / "keep.txt").exists()  # nothing outside runs_dir was touched


def test_infer_refusals_are_one_line(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.infer import main

    scene = str(sorted(data.glob("K1_*"))[0])
    invivo = write_dataset(tmp_path / "invivo", robotic=False)
    out = str(tmp_path / "x.png")
    for argv, expected in (
        (["--detector", "orb", "--scene", scene, "--index", "999", "--out", out], "--index 999: the scene"),
        (["--detector", "orb", "--scene", scene, "--index", "-1", "--out", out], "--index -1: the scene"),
        (["--detector", "orb", "--scene", "/nonexistent", "--out", out], "nonexistent: scene folder not found"),
        (["--detector", "orb", "--scene", str(sorted(invivo.glob("P1_*"))[0]), "--pair", "real", "--out", out],
         "pairs with a second view need poses"),
        (["--detector", "orb", "--scene", scene, "--out", str(tmp_path / "x.xyz")], "x.xyz: not an image type"),
    ):
        assert expected in _refusal(main, argv, capsys, monkeypatch), argv


def test_evaluate_and_export_refusals_are_one_line(data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.evaluate import main as evaluate
    from hykey_lit.export import main as export

    blocker = tmp_path / "file"
    blocker.write_text("a file where a folder should be")
    line = _refusal(evaluate, ["--detector", "orb", "--data", str(data), "--step", "1", "--out",
                               str(blocker / "eval"), "--no-figures"], capsys, monkeypatch)
    assert str(blocker) in line and "Not a directory" in line
    line = _refusal(export, [str(tmp_path / "none.ckpt"), "--to", "reference", str(tmp_path / "o.ckpt")], capsys,
                    monkeypatch)
    assert "none.ckpt: no such checkpoint file or folder" in line


@pytest.mark.slow
def test_a_command_line_refusal_exits_2_with_one_line_and_debug_shows_the_traceback(data: Path, tmp_path: Path
                                                                                    ) -> None:
    argv = [sys.executable, "-m", "hykey_lit.infer", "--detector", "orb", "--scene", str(tmp_path / "none"),
            "--out", str(tmp_path / "x.png")]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0, done.stderr
    assert done.stderr.startswith("error: ") and "none: scene folder not found" in done.stderr
    debug = subprocess.run([*argv, "--debug"], capture_output=True, text=True, timeout=120)
    assert debug.returncode == 1 and "Traceback" in debug.stderr and "SceneError" in debug.stderr


def test_symlink_loops_in_a_dataset_are_tolerated_or_refused_naming_them(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.evaluate import main as evaluate
    from hykey_lit.evaluation.benchmark import data_fingerprint

    root = write_dataset(tmp_path / "robotic")
    scene = sorted(root.glob("K3_*"))[0]
    before = data_fingerprint(root)
    (scene / "again").symlink_to(scene, target_is_directory=True)  # a folder linking to itself: read once
    assert data_fingerprint(root) == before
    (scene / "HSI" / "00000009.npy").symlink_to("00000009.npy")  # a frame linking to itself
    line = _refusal(evaluate, ["--detector", "orb", "--data", str(root), "--step", "1", "--out",
                               str(tmp_path / "eval"), "--no-figures"], capsys, monkeypatch)
    assert "00000009.npy" in line, line


def test_sweep_files_are_checked_before_any_trial(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.commands.sweep import main as sweep
    from hykey_lit.sweep.spec import SweepSpecError, load_spec

    base = "name: s\nbase: tiny\nmetric: val/score\nstorage: sqlite:///{db}\nbudget: {{trials: 1}}\n"
    space = "search:\n  model.lr: {type: float, low: 0.001, high: 0.1}\n"
    cases = {
        space + "report:\n  metrics:\n    - {label: m, key: test/pose/maa@11}\n":
            "report.metrics: no run logs 'test/pose/maa@11'; close to it: test/pose/maa@10",
        "search:\n  model.lr: {type: float, low: abc, high: 0.1}\n": "search.model.lr.low: expected float, got abc",
    }
    for i, (body, message) in enumerate(cases.items()):
        path = tmp_path / f"s{i}.yaml"
        path.write_text(base.format(db=tmp_path / "s.db") + body)
        with pytest.raises(SweepSpecError, match=message):
            load_spec(path)
    good = tmp_path / "good.yaml"
    good.write_text(base.format(db=tmp_path / "good.db") + space)
    line = _refusal(sweep, ["run", str(good), "--workers", "0"], capsys, monkeypatch)
    assert "--workers 0: at least 1 worker" in line and not (tmp_path / "good.db").exists()
    (tmp_path / "good.db").write_bytes(b"not a database, " * 100)  # damaged
    line = _refusal(sweep, ["status", str(good)], capsys, monkeypatch)
    assert f"{tmp_path / 'good.db'}: the study's storage cannot be used" in line and "not a database" in line


def test_degenerate_poses_are_refused_and_missing_frames_are_warned_of(tmp_path: Path) -> None:
    import warnings

    from hykey_lit.data import SceneError, open_scene, read_poses

    root = write_dataset(tmp_path / "robotic")
    scene = sorted(root.glob("K1_*"))[0]
    poses = scene / "hsi_poses.csv"
    lines = poses.read_text().splitlines()
    cells = lines[2].split(",")
    cells[4:8] = ["2e-6", "0", "0", "0"]  # w, x, y, z of frame 1: norm 2e-6
    poses.write_text("\n".join([lines[0], lines[1], ",".join(cells), *lines[3:]]) + "\n")
    with pytest.raises(SceneError, match=r"hsi_poses.csv: line 3: the quaternion \(w, x, y, z\) has norm 2e-06"):
        read_poses(poses)
    other = sorted(root.glob("K2_*"))[0]
    (other / "HSI" / "00000002.npy").unlink()  # a frame left out of a subsampled video
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        open_scene(other, check_values=False)
    assert any("frame ids are missing" in str(w.message) for w in caught)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare (util-linux) for a read-only mount")
def test_a_study_on_a_read_only_disk_reports_and_refuses_to_run_in_one_line(tmp_path: Path) -> None:
    """status and report read the study without writing (a shared read-only database serves); run says in one
    line that the storage cannot be written. Root ignores file permissions, hence a read-only bind mount."""
    from hykey_lit.sweep.spec import load_spec
    from hykey_lit.sweep.study import open_study

    disk = tmp_path / "ro"
    disk.mkdir()
    spec = tmp_path / "s.yaml"
    spec.write_text(f"name: s\nbase: tiny\nmetric: val/score\nstorage: sqlite:///{disk}/s.db\nbudget: {{trials: 1}}\n"
                    "search:\n  model.lr: {type: float, low: 0.001, high: 0.1}\n")
    open_study(load_spec(spec))
    sweep = f"{sys.executable} -m hykey_lit.sweep"
    script = (f"mount --bind {disk} {disk} && mount -o remount,ro,bind {disk} && "
              f"{{ {sweep} status {spec}; echo rc=$?; {sweep} report {spec} --out {tmp_path}/report --no-wandb "
              f"> /dev/null; echo rc=$?; {sweep} run {spec}; echo rc=$?; }}")
    done = subprocess.run(["unshare", "-rm", "sh", "-c", script], capture_output=True, text=True, timeout=300)
    if done.returncode and "mount" in done.stderr:
        pytest.skip(f"no user-namespace mount here: {done.stderr.strip()[:200]}")
    codes = [line for line in done.stdout.splitlines() if line.startswith("rc=")]
    assert codes == ["rc=0", "rc=0", "rc=2"], done.stdout + done.stderr
    assert "study s-tiny" in done.stdout and (tmp_path / "report" / "table.md").exists()
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "Traceback" not in done.stderr, done.stderr
    assert f"sqlite:///{disk}/s.db: the study's storage cannot be used" in errors[0]
    assert "readonly database" in errors[0] and "writable" in errors[0]


# -- the cases of the bad-input corpus that were not one line ---------------------------------------------------
def test_a_calibration_that_is_not_xml_is_one_line_from_the_api_fit_and_evaluate(
        tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.data import SceneError, open_scene
    from hykey_lit.evaluate import main as evaluate
    from hykey_lit.fit import main as fit

    root = write_dataset(tmp_path / "robotic")
    calibration = root / "calibration" / "HSI" / "calibration_data.xml"
    for text in ("this is not XML at all\n", "<?xml version=\"1.0\"?>\n<opencv_storage>\n<camera_matrix>abc"
                 "</camera_matrix>\n</opencv_storage>\n", "%YAML:1.0\n---\n- 1\n- 2\n"):
        calibration.write_text(text)
        with pytest.raises(SceneError, match="calibration_data.xml: "):
            open_scene(sorted(root.glob("K1_*"))[0])
        line = _refusal(evaluate, ["--detector", "orb", "--data", str(root), "--step", "1", "--out",
                                   str(tmp_path / "eval"), "--no-figures"], capsys, monkeypatch)
        assert "calibration_data.xml: " in line, line
        line = _refusal(fit, _fit(root, tmp_path / "runs", "--overwrite", "true"), capsys, monkeypatch)
        assert "calibration_data.xml: " in line, line


@pytest.mark.skipif(not hasattr(__import__("os"), "mkfifo"), reason="needs FIFOs")
def test_a_fifo_in_place_of_a_frame_is_refused_by_evaluate_within_a_bound(tmp_path: Path) -> None:
    import os

    root = write_dataset(tmp_path / "robotic")
    frame = sorted(root.glob("K3_*"))[0] / "HSI" / "00000002.npy"  # the test split's scene
    frame.unlink()
    os.mkfifo(frame)
    argv = [sys.executable, "-m", "hykey_lit.evaluate", "--detector", "orb", "--data", str(root), "--step", "1",
            "--out", str(tmp_path / "eval"), "--no-figures"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)  # it hung forever before
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert done.returncode == 2 and len(errors) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "00000002.npy: not a regular file" in errors[0]


def test_a_fifo_outside_the_split_is_never_opened(tmp_path: Path) -> None:
    """The cache's fingerprint reads the files of the split's scenes only, and opens no special file."""
    import os

    from hykey_lit.evaluation.benchmark import data_fingerprint

    root = write_dataset(tmp_path / "robotic")
    before = data_fingerprint(root, "test")
    os.mkfifo(sorted(root.glob("K1_*"))[0] / "HSI" / "00000009.npy")  # a train scene
    assert data_fingerprint(root, "test") == before
    os.mkfifo(root / "notes.fifo")  # beside the scenes: counted by name, never opened
    assert data_fingerprint(root, "test") != before


def test_a_postgres_storage_without_its_driver_names_the_extra(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.commands.sweep import main as sweep

    spec = tmp_path / "s.yaml"
    spec.write_text("name: s\nbase: tiny\nmetric: val/score\nstorage: postgresql+psycopg://u:p@localhost/db\n"
                    "budget: {trials: 1}\nsearch:\n  model.lr: {type: float, low: 0.001, high: 0.1}\n")
    for module in ("psycopg", "psycopg2"):
        monkeypatch.setitem(sys.modules, module, None)  # import psycopg now fails as if it were not installed
    line = _refusal(lambda argv: sweep(argv), ["status", str(spec)], capsys, monkeypatch)
    assert "postgresql+psycopg://u:p@localhost/db: the database driver" in line
    assert 'pip install -e ".[postgres]"' in line


def test_a_fit_option_error_is_the_reason_alone(tmp_path: Path, data: Path) -> None:
    for option, reason in ((["--bogus", "1"], "unrecognized arguments: --bogus 1"),
                           (["--trainer.max_epochs", "abc"], 'Parser key "trainer.max_epochs"')):
        argv = [sys.executable, "-m", "hykey_lit.fit", *_fit(data, tmp_path / "runs", *option)]
        done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
        lines = [line for line in done.stderr.splitlines() if line.strip() and not line.startswith("INFO")]
        assert done.returncode == 2 and len(lines) == 1, done.stderr
        assert lines[0].startswith("error: ") and reason in lines[0] and "--help lists the options" in lines[0]
        assert "usage:" not in done.stderr


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare (util-linux) for a small tmpfs")
def test_fit_on_a_full_disk_names_the_file_it_was_writing(tmp_path: Path, data: Path) -> None:
    disk = tmp_path / "disk"
    disk.mkdir()
    fit = " ".join([sys.executable, "-m", "hykey_lit.fit", *_fit(data, disk / "runs", "--trainer.max_epochs", "1")])
    done = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=16k tmpfs {disk} && {fit}"],
                          capture_output=True, text=True, timeout=300)
    if done.returncode and "mount" in done.stderr:
        pytest.skip(f"no user-namespace tmpfs here: {done.stderr.strip()[:200]}")
    errors = [line for line in done.stderr.splitlines() if line.startswith("error:")]
    assert done.returncode == 2 and len(errors) == 1 and "Traceback" not in done.stderr, done.stderr
    assert __import__("re").match(rf"error: {disk}/runs/tiny/\S+: No space left on device$", errors[0]), errors


def test_a_prediction_cache_replaced_by_a_pickle_is_recomputed_and_runs_nothing(tmp_path: Path, data: Path,
                                                                               capsys: pytest.CaptureFixture) -> None:
    import os
    import pickle

    from hykey_lit.evaluation import EvalConfig, evaluate
    from hykey_lit.evaluation.detectors import ClassicalDetector

    config = EvalConfig(data=str(data), split="test", step=1, top_k=64)
    detector = ClassicalDetector("orb", 64)
    first = evaluate(detector, config, tmp_path / "eval", figures=False, progress=False)
    (cache,) = (tmp_path / "eval" / "cache").glob("*.npz")
    assert cache.with_suffix(".json").is_file()  # one sidecar per cache file, under the cache's own name
    marker = tmp_path / "PWNED"

    class Exploit:
        def __reduce__(self) -> tuple:
            return os.system, (f"touch {marker}",)

    torch_pickle = pickle.dumps(Exploit())
    object_array = tmp_path / "objects.npz"
    np.savez(object_array, meta=np.array([Exploit()], dtype=object))
    for payload in (torch_pickle, object_array.read_bytes(), cache.read_bytes()[:200], b""):
        cache.write_bytes(payload)
        again = evaluate(detector, config, tmp_path / "eval", figures=False, progress=False)
        assert again["overall"] == first["overall"]
        assert "not a usable prediction cache" in capsys.readouterr().out
        assert not marker.exists()
