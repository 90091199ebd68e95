"""A simulated HyKey release, as a researcher downloads it: scenes at the camera's size in the whole format,
the release's split files and band stats under ``configs/``, its checkpoints under ``checkpoints/hykey/``.
Everything reads with no edits, and a released checkpoint scores exactly as its hykey_lit twin."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from helpers import RELEASE_TEST, RELEASE_TRAIN, RELEASE_VAL, write_release
from hykey_lit import HyKeyNet
from hykey_lit.data import HyKeyDataModule, SceneError, load_band_stats, read_splits
from hykey_lit.evaluate import main as evaluate_main
from hykey_lit.training import HyKeyLitModule


def _network() -> HyKeyNet:
    torch.manual_seed(2)
    net = HyKeyNet(channels=(4, 8, 8), dim=16).eval()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, (torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
                m.running_var.uniform_(0.5, 1.5)
    return net


@pytest.fixture(scope="module")
def release(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return write_release(tmp_path_factory.mktemp("release"), _network())


def test_the_release_splits_and_band_stats_are_read_as_shipped(release: dict[str, Path]) -> None:
    root = release["root"]
    splits = read_splits(root)
    assert splits == {"test": [RELEASE_TEST], "val": [RELEASE_VAL], "train": [RELEASE_TRAIN]}
    dm = HyKeyDataModule(robotic_root=str(root), num_workers=0)
    assert dm.band_stats_file() == root / "configs" / "band_stats.npz"
    np.testing.assert_array_equal(dm.band_stats().hi, load_band_stats(root / "configs" / "band_stats.npz").hi)
    scene = dm.scenes("robotic", "test")[0]
    assert scene.cube_size == (272, 512) and scene.has_rgb and scene.rgb(0).shape == (3, 272, 512)
    # infer and the public loader take the released folder too; the released widths come from the file
    from hykey_lit import load_detector
    from hykey_lit.infer import main as infer_main

    drawn = infer_main(["--checkpoint", str(release["checkpoints"]), "--scene", str(root / RELEASE_TEST),
                        "--out", str(root.parent / "pair.png"), "--top-k", "64"])
    assert drawn["keypoints0"] > 0 and (root.parent / "pair.png").stat().st_size > 0
    assert load_detector(release["checkpoints"]).network.init_args["channels"] == [4, 8, 8]
    # a split naming a scene that is not there: one line naming it and the file
    (root / "configs" / "validation_set.yaml").write_text("spectral:\n  acquisition_folders: [K2_missing]\n")
    try:
        with pytest.raises(SceneError, match=r"validation_set.yaml: lists scene K2_missing which is not in"):
            HyKeyDataModule(robotic_root=str(root), num_workers=0).scenes("robotic", "val")
    finally:
        (root / "configs" / "validation_set.yaml").write_text(
            f"spectral:\n  acquisition_folders: [{RELEASE_VAL}]\n")


@pytest.mark.slow
def test_a_released_checkpoint_folder_evaluates_as_its_hykey_lit_twin(release: dict[str, Path], tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture) -> None:
    root = release["root"]
    released = evaluate_main(["--detector", str(release["checkpoints"]), "--data", str(root),
                              "--out", str(tmp_path / "released"), "--no-figures"])["hykey"]
    assert released["config"]["protocol"] == "paper" and released["config"]["top_k"] == 1024
    # the same weights saved by fit, with the band stats fit saves (the release's file, as fit would use it)
    net = _network()
    module = HyKeyLitModule(network=net)
    stats = load_band_stats(root / "configs" / "band_stats.npz")
    twin = tmp_path / "twin" / "checkpoints" / "best.ckpt"
    twin.parent.mkdir(parents=True)
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": dict(module.hparams),
                "band_stats": {"lo": torch.from_numpy(stats.lo), "hi": torch.from_numpy(stats.hi),
                               "radiometric": False}}, twin)
    capsys.readouterr()
    ours = evaluate_main(["--detector", str(twin), "--data", str(root), "--out", str(tmp_path / "ours"),
                          "--no-figures"])["twin-best"]
    # a checkpoint's own band stats win over the data's, with a notice (here they are the same numbers)
    assert "the data's own" in capsys.readouterr().out
    assert released["overall"] == ours["overall"] and released["overall"]["pose/pairs"] == 27
    for name in ("planar.csv", "pose.csv"):
        assert (tmp_path / "released" / "hykey" / name).read_bytes() == (tmp_path / "ours" / "twin-best" /
                                                                          name).read_bytes(), name
    reference = evaluate_main(["--detector", str(release["best"]), "--data", str(root), "--protocol", "reference",
                               "--out", str(tmp_path / "reference"), "--no-figures"])
    summary = json.loads((tmp_path / "reference" / "mean=0.6300" / "summary.json").read_text())
    config = next(iter(reference.values()))["config"]
    assert summary["config"] == config
    assert (config["protocol"], config["top_k"], config["step"], config["frames_per_scene"],
            config["partner_rule"], config["whole_counts"]) == ("reference", 400, 25, 500, "larger_motion", True)
    assert summary["overall"] != released["overall"]  # 400 whole-count keypoints are not 1,024 float ones
