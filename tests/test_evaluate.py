"""`python -m hykey_lit.evaluate`, its cache, the comparison table, and the learned baselines."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from hykey_lit.config_checks import ConfigError
from hykey_lit.data import SceneError, open_scene
from hykey_lit.evaluate import format_table
from hykey_lit.evaluate import main as evaluate_main
from hykey_lit.evaluation import ClassicalDetector, EvalConfig, evaluate
from hykey_lit.evaluation.correspondence import exact_match_precision_recall, project_with_depth
from hykey_lit.models import HSAlikeNet, HSSPNNet, intensity_mask
from hykey_lit.training import HyKeyLitModule


def test_sift_benchmark_writes_tables_and_reuses_its_cache(tiny_data: dict, tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    root = str(Path(tiny_data["robotic"]).parent)
    config = EvalConfig(data=root, split="test", step=3, top_k=200)
    detector = ClassicalDetector("sift", 200)
    results = evaluate(detector, config, tmp_path / "sift", figures=True, progress=False)
    overall = results["overall"]
    assert overall["pose/pairs"] > 0 and "exact/precision@3" in overall
    # SIFT on exact warps of smooth synthetic tissue (measured 0.85 / 0.87 / 0.88): with H^-1 in place of H the
    # MMA falls near 0; the values grow with the threshold
    assert overall["planar/mma@3"] > 0.7 and overall["planar/mha@3"] > 0.6 and overall["planar/rep@3"] > 0.3
    assert overall["planar/mma@1"] <= overall["planar/mma@3"] <= overall["planar/mma@5"]
    # the one match-figure builder drew a planar and a real pair per scene
    assert list((tmp_path / "sift" / "figures").glob("planar_*.png")) and list(
        (tmp_path / "sift" / "figures").glob("real_*.png"))
    for name in ("planar.csv", "pose.csv", "summary.json", "scene_summary.csv", "figures/pose_success.png"):
        assert (tmp_path / "sift" / name).stat().st_size > 0, name
    assert set(json.loads((tmp_path / "sift" / "summary.json").read_text())["scenes"]) == set(results["scenes"])
    # the cache is reused for the same detector, config and data ...
    monkeypatch.setattr(detector, "detect", lambda cubes: (_ for _ in ()).throw(AssertionError("recomputed")))
    again = evaluate(detector, config, tmp_path / "sift", figures=False, progress=False)
    assert again["overall"] == overall
    # ... and not for another config, or with overwrite
    with pytest.raises(AssertionError, match="recomputed"):
        evaluate(detector, EvalConfig(data=root, split="test", step=2, top_k=200), tmp_path / "sift",
                 figures=False, progress=False)
    with pytest.raises(AssertionError, match="recomputed"):
        evaluate(detector, config, tmp_path / "sift", overwrite=True, figures=False, progress=False)


def test_compare_table_marks_best_and_second() -> None:
    rows = {"a": {"planar/rep_auc": 0.5, "pose/maa@10": 0.3}, "b": {"planar/rep_auc": 0.7, "pose/maa@10": 0.1},
            "c": {"planar/rep_auc": 0.6, "pose/maa@10": 0.2}}
    text = format_table(rows)
    assert "**70.00**" in text and "<u>60.00</u>" in text and "**30.00**" in text and "<u>20.00</u>" in text
    assert text.splitlines()[0].startswith("| detector | Rep AUC | MS AUC | MMA AUC | MHA AUC | mAA@5")


@pytest.mark.slow
def test_cli_compare_with_a_checkpoint(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.fit import main as fit_main

    fit_main(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--wandb.enabled", "false", "--test", "false",
              "--data.robotic_root", str(tiny_data["robotic"]), "--data.invivo_root", str(tiny_data["invivo"])])
    ckpt = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    out = evaluate_main(["--compare", str(ckpt), "orb", "--data", str(tiny_data["robotic"]), "--step", "3",
                         "--top-k", "128", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert set(out) == {"tiny-last", "orb"}
    assert "| tiny-last |" in (tmp_path / "eval" / "compare.md").read_text()


def test_exact_matches_from_depth_are_correct_for_true_correspondences(tiny_data: dict) -> None:
    scene = open_scene(sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0])
    k = scene.K
    r, t = scene.relative_pose(0, 2)
    depth = scene.depth(0)
    v, u = np.nonzero(depth[4:-4, 4:-4] > 0)
    kp0 = np.stack([u + 4, v + 4], axis=1)[::7].astype(np.float64)
    proj, _, _ = project_with_depth(kp0, depth, k, k, r, t)
    record = {"frame0": scene.frame_ids[0], "frame2": scene.frame_ids[2], "K0": k, "K2": k, "R_02": r, "t_02": t,
              "pred": [{"keypoints": kp0}, None, {"keypoints": proj}]}
    identity = np.stack([np.arange(len(kp0))] * 2, axis=1)
    good = exact_match_precision_recall(scene, record, identity)
    shuffled = exact_match_precision_recall(scene, record, np.stack([np.arange(len(kp0)),
                                                                     np.roll(np.arange(len(kp0)), 5)], axis=1))
    assert good["exact_precision"] > 0.95 and good["exact_recall"] > 0.9
    assert shuffled["exact_precision"] < 0.1
    # the localisation: view-2 points moved by a known (0.6, -0.8) px (1 px) are 1 px from the true projection
    record["pred"][2] = {"keypoints": proj + np.array([0.6, -0.8])}
    moved = exact_match_precision_recall(scene, record, identity)
    assert good["exact_loc"] < 1e-6 and moved["exact_loc"] == pytest.approx(1.0, abs=1e-6)
    record["pred"][2] = {"keypoints": proj + 5.0}
    assert np.isnan(exact_match_precision_recall(scene, record, identity)["exact_loc"])  # none correct


@pytest.mark.parametrize("cls", [HSAlikeNet, HSSPNNet])
def test_baselines_share_the_interface_and_train(cls: type, tiny_data: dict) -> None:
    net = cls(channels=(8, 8, 16, 16), dim=16)
    x = torch.rand(2, 16, 48, 64) * 0.6 + 0.2
    x[0, :, :5] = 0
    out = net(x)
    assert out["scores"].shape == (2, 1, 48, 64) and out["descriptors"].shape == (2, 16, 48, 64)
    assert torch.equal(out["valid"], intensity_mask(x)) and (out["scores"][0, :, :5] == 0).all()
    found = net.eval().detect(x, top_k=20)
    assert all(f["keypoints"].shape[0] <= 20 and f["descriptors"].shape[1] == 16 for f in found)
    from hykey_lit.data import HyKeyDataModule

    dm = HyKeyDataModule(robotic_root=str(tiny_data["robotic"]), batch_size=2, frames_per_epoch=2, num_workers=0,
                         partner_stride=2, partner_max_offset=6)
    module = HyKeyLitModule(network=net.train(), top_k=32)
    losses = module.compute_losses(next(iter(dm.train_dataloader())), epi_weight=0.25)
    sum(losses.values()).backward()
    assert all(torch.isfinite(v) for v in losses.values())
    assert sum(float(p.grad.abs().sum()) for p in net.parameters() if p.grad is not None) > 0


def test_rgb_baseline_uses_the_registered_rgb_frames(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.evaluation import make_detector

    config = EvalConfig(data=str(tiny_data["robotic"]), split="test", step=3, top_k=200, max_frames=4)
    rgb = evaluate(make_detector("sift-rgb", 200), config, tmp_path / "rgb", figures=False, progress=False)
    hsi = evaluate(make_detector("sift", 200), config, tmp_path / "hsi", figures=False, progress=False)
    assert rgb["detector"] == "sift-rgb" and rgb["overall"]["planar/pairs"] == 4
    assert rgb["overall"] != hsi["overall"]  # different input images
    from hykey_lit.data import PairDataset

    scene = open_scene(sorted(Path(tiny_data["robotic"]).glob("K3_*"))[0])
    sample = PairDataset([scene], "robotic", True, augment_strength=0.0, partner_offset=3, with_rgb=True)[(0, 0)]
    assert sample["rgb0"].shape == (3, 48, 64) and sample["rgb2"].shape == (3, 48, 64)


def test_compare_on_data_without_real_pairs_invents_no_pose_numbers(tiny_data: dict, tmp_path: Path) -> None:
    out = evaluate_main(["--compare", "sift", "orb", "--data", str(tiny_data["invivo"]), "--step", "3",
                         "--top-k", "128", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert set(out) == {"sift", "orb"}
    assert not any(k.startswith("pose/") for r in out.values() for k in r["overall"])
    summary = json.loads((tmp_path / "eval" / "sift" / "summary.json").read_text())
    assert not any(k.startswith("pose/") for k in summary["overall"])
    table, differences = (tmp_path / "eval" / "compare.md").read_text().split("\n\nPaired differences")
    header, _, *lines = table.splitlines()
    pose = [i for i, c in enumerate(header.split("|")[1:-1]) if c.strip().startswith("mAA@")]
    rows = [line.split("|")[1:-1] for line in lines]
    assert len(rows) == 2 and len(pose) == 3 and header.split("|")[-2].strip() == "Loc@3 px"
    assert "±" in rows[0][-1]  # SIFT's localisation (on the planar pairs) has its interval
    for row in rows:
        assert [row[i].strip() for i in pose] == ["–", "–", "–"]  # mAA@5/10/20: no pairs, no number, no bold
    (difference,) = [line.split("|")[1:-1] for line in differences.splitlines() if line.startswith("| sift − orb")]
    assert [difference[i].strip() for i in pose] == ["–", "–", "–"] and "[" in difference[1]  # planar: an interval


def test_table_shows_missing_and_nan_as_dashes_and_never_bold() -> None:
    rows = {"a": {"planar/rep_auc": 0.5, "pose/maa@10": float("nan")}, "b": {"planar/rep_auc": 0.7}}
    text = format_table(rows)
    assert "**70.00**" in text and "**–**" not in text and "0.00" not in text.replace("50.00", "").replace("70.00", "")


def test_the_cache_never_serves_predictions_of_changed_data(tiny_data: dict, tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """The cache is keyed on the data's files: after the test frames are rewritten in place it recomputes."""
    import shutil

    root = tmp_path / "data"
    shutil.copytree(tiny_data["robotic"], root)
    config = EvalConfig(data=str(root), split="test", step=3, top_k=100, max_frames=2)
    detector = ClassicalDetector("sift", 100)
    evaluate(detector, config, tmp_path / "out", figures=False, progress=False)
    for scene in (root / "splits" / "test.yaml").read_text().split():
        for frame in (root / scene.strip("- ")).glob("HSI/*.npy"):
            np.save(frame, np.load(frame) // 2)  # same name, same size: other counts
    monkeypatch.setattr(detector, "detect", lambda cubes: (_ for _ in ()).throw(AssertionError("recomputed")))
    with pytest.raises(AssertionError, match="recomputed"):
        evaluate(detector, config, tmp_path / "out", figures=False, progress=False)


def test_a_split_is_a_name_or_the_path_of_a_split_file_of_either_form(tiny_data: dict, tmp_path: Path) -> None:
    import shutil

    import yaml

    root = tmp_path / "data"
    shutil.copytree(tiny_data["invivo"], root)
    test = yaml.safe_load((root / "splits" / "test.yaml").read_text())
    test = test["scenes"] if isinstance(test, dict) else test
    release_form = tmp_path / "elsewhere" / "test_set.yaml"  # the reference code's file, outside the dataset
    release_form.parent.mkdir()
    release_form.write_text(yaml.safe_dump({"spectral": {"acquisition_folders": test}}))
    argv = ["--detector", "sift", "--data", str(root), "--top-k", "64", "--max-frames", "2", "--no-figures"]
    by_name = evaluate_main([*argv, "--split", "test", "--out", str(tmp_path / "a")])
    by_path = evaluate_main([*argv, "--split", str(release_form), "--out", str(tmp_path / "b")])
    assert by_path["sift"]["overall"] == by_name["sift"]["overall"]
    # the file's scenes are part of the cache key: rewritten under the same path, it is read again
    other = yaml.safe_load((root / "splits" / "val.yaml").read_text())
    other = other["scenes"] if isinstance(other, dict) else other
    release_form.write_text(yaml.safe_dump({"spectral": {"acquisition_folders": other}}))
    again = evaluate_main([*argv, "--split", str(release_form), "--out", str(tmp_path / "b")])
    assert {s for s in again["sift"]["scenes"]} == set(other) != set(test)
    with pytest.raises(SceneError, match=".*nowhere/test_set.yaml: split file not found"):
        evaluate_main([*argv, "--split", str(tmp_path / "nowhere" / "test_set.yaml"), "--out", str(tmp_path / "c")])


def test_only_the_split_a_command_reads_must_exist(tiny_data: dict, tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "data"
    shutil.copytree(tiny_data["invivo"], root)
    for name in ("train", "val"):
        (root / "splits" / f"{name}.yaml").unlink()
    out = evaluate_main(["--detector", "sift", "--data", str(root), "--split", "test", "--top-k", "64",
                         "--max-frames", "2", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert out["sift"]["overall"]["planar/pairs"] == 2
    with pytest.raises(SceneError, match=".*splits/nosuch.yaml: split file not found"):
        evaluate_main(["--detector", "sift", "--data", str(root), "--split", "nosuch", "--out", str(tmp_path / "e")])


@pytest.mark.slow
def test_checkpoints_carry_their_band_stats_to_evaluate_and_infer(tiny_data: dict, tmp_path: Path) -> None:
    """One normalisation everywhere: the stats a model was trained with are in its checkpoint, and evaluate and
    infer use them unless --band-stats says otherwise."""
    from hykey_lit.data import BandStats, load_band_stats, save_band_stats
    from hykey_lit.evaluation import make_detector
    from hykey_lit.fit import main as fit_main
    from hykey_lit.infer import infer_pair

    stats_file = tmp_path / "stats.npz"
    custom = BandStats(np.full(16, 20.0), np.full(16, 1500.0))
    save_band_stats(stats_file, raw=custom)
    fit_main(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--wandb.enabled", "false", "--test", "false",
              "--data.robotic_root", str(tiny_data["robotic"]), "--data.invivo_root", str(tiny_data["invivo"]),
              "--data.band_stats", str(stats_file)])
    ckpt = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    detector = make_detector(str(ckpt), 64)
    assert np.allclose(detector.band_stats.lo, 20.0) and np.allclose(detector.band_stats.hi, 1500.0)
    args = ["--detector", str(ckpt), "--data", str(tiny_data["robotic"]), "--step", "3", "--top-k", "64",
            "--max-frames", "3", "--no-figures"]
    own = evaluate_main([*args, "--out", str(tmp_path / "own")])["tiny-last"]
    used = load_band_stats(tmp_path / "own" / "tiny-last" / "band_stats.npz")
    assert np.allclose(used.lo, 20.0) and np.allclose(used.hi, 1500.0)
    camera = tmp_path / "camera.npz"
    save_band_stats(camera, raw=load_band_stats())
    other = evaluate_main([*args, "--out", str(tmp_path / "camera"), "--band-stats", str(camera)])["tiny-last"]
    assert own["overall"] != other["overall"]  # the normalisation reaches the network
    scene = sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0]
    a = infer_pair(detector, scene, 1, out=tmp_path / "a.png")
    b = infer_pair(detector, scene, 1, out=tmp_path / "b.png", band_stats=str(camera))
    assert a != b


def test_compare_shows_intervals_and_marks_no_lead_between_identical_detectors(tiny_data: dict, tmp_path: Path) -> None:
    root = str(Path(tiny_data["robotic"]).parent)
    out = evaluate_main(["--compare", "sift", "sift", "--data", root, "--step", "3", "--top-k", "128",
                         "--max-frames", "6", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert set(out) == {"sift", "sift-1"} and out["sift"]["overall"] == out["sift-1"]["overall"]
    table = (tmp_path / "eval" / "compare.md").read_text()
    assert table.count("±") >= 2 * 4  # every planar AUC of both rows has its interval
    assert "**" not in table and "<u>" not in table  # the same detector twice: every lead is a tie


def test_a_group_of_seeds_is_one_row_with_intervals_over_seeds_and_pairs(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.evaluation.compare import per_pair

    root, out_dir = str(Path(tiny_data["robotic"]).parent), tmp_path / "eval"
    # two "seeds" that differ (SIFT and ORB), against SIFT alone: the group's row is the mean of its runs
    out = evaluate_main(["--compare", "pair=sift,orb", "sift", "--data", root, "--step", "3", "--top-k", "128",
                         "--max-frames", "6", "--out", str(out_dir), "--no-figures"])
    assert set(out) == {"pair.seed0", "pair.seed1", "sift"}
    from hykey_lit.metrics.names import PLANAR_AUCS

    key = PLANAR_AUCS[0].key  # Rep AUC
    runs = [per_pair(out_dir / name, PLANAR_AUCS[0]) for name in ("pair.seed0", "pair.seed1")]
    alone = per_pair(out_dir / "sift", PLANAR_AUCS[0])
    shared = sorted(set(runs[0]) & set(runs[1]) & set(alone))
    expected = np.mean([[r[k] for k in shared] for r in runs]) - np.mean([alone[k] for k in shared])
    table = (out_dir / "compare.md").read_text()
    mean = 50 * (out["pair.seed0"]["overall"][key] + out["pair.seed1"]["overall"][key])
    assert f"| pair | {mean:.2f} ± " in table and "Seeds: pair 2" in table
    difference = re.search(r"^\| pair − sift \| ([+-][\d.]+) \[([+-][\d.]+), ([+-][\d.]+)\]", table, flags=re.M)
    assert difference is not None and float(difference[1]) == pytest.approx(expected, abs=0.006)
    assert float(difference[2]) < float(difference[1]) < float(difference[3])


@pytest.mark.parametrize("item, message", [("pair=", "a group is LABEL=CKPT,CKPT"),
                                           ("=sift", "a group is LABEL=CKPT,CKPT")])
def test_a_malformed_group_is_refused_in_one_line(item: str, message: str, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=message):
        evaluate_main(["--compare", item, "sift", "--data", str(tmp_path), "--out", str(tmp_path / "e")])
