"""HyKeyLitModule and `python -m hykey_lit.fit` on the tiny synthetic data."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from hykey_lit import HyKeyNet
from hykey_lit.config_checks import ConfigError
from hykey_lit.cpu_backend.descriptor_field import HeadDescriptorField
from hykey_lit.data import HyKeyDataModule
from hykey_lit.fit import main as fit_main
from hykey_lit.losses import objective as objective_code
from hykey_lit.training import HyKeyLitModule


@pytest.fixture(scope="module")
def batch(tiny_data: dict) -> dict:
    dm = HyKeyDataModule(robotic_root=str(tiny_data["robotic"]), invivo_root=str(tiny_data["invivo"]),
                         batch_size=4, frames_per_epoch=4, num_workers=0, partner_stride=2, partner_max_offset=6)
    return next(iter(dm.train_dataloader()))


def small_module(**kwargs) -> HyKeyLitModule:
    torch.manual_seed(0)
    return HyKeyLitModule(network=HyKeyNet(channels=(4, 8, 8), dim=8), top_k=32, **kwargs)


def test_every_term_sends_gradient_to_the_network(batch: dict) -> None:
    module = small_module()
    names = ["pk", "rp", "rel", "desc", "epi"]
    for name in names:
        module.zero_grad()
        losses = module.compute_losses(batch, epi_weight=0.25)
        assert set(losses) == set(names)
        assert torch.isfinite(losses[name]), name
        losses[name].backward()
        grads = [p.grad for p in module.network.parameters() if p.grad is not None]
        assert grads and sum(float(g.abs().sum()) for g in grads) > 0, name
        # every term reaches the encoder, through the head
        assert module.network.stages[0].units[0].conv.weight.grad.abs().sum() > 0, name


def test_zero_weight_removes_the_term_and_the_second_view(batch: dict) -> None:
    module = small_module(weights={"rp": 0.0})
    seen = []
    module.network.register_forward_hook(lambda m, i, o: seen.append(i[0].shape[0]))
    losses = module.compute_losses(batch, epi_weight=0.0)
    assert "rp" not in losses and "epi" not in losses and "desc" in losses
    assert seen == [2 * batch["image0"].shape[0]]  # I0 and I1 only while the epipolar term is off
    module.compute_losses(batch, epi_weight=0.25)
    assert seen[-1] == 2 * batch["image0"].shape[0] + batch["index2"].numel()


def test_losses_are_the_same_with_sparse_and_dense_descriptors(batch: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    module = small_module()
    calls = []
    sample = HeadDescriptorField.sample
    monkeypatch.setattr(HeadDescriptorField, "sample", lambda self, pts: calls.append(1) or sample(self, pts))
    torch.manual_seed(5)  # the same random points in both runs
    sparse = module.compute_losses(batch, epi_weight=0.25)
    assert len(calls) == 3  # I0, I1 and I2 read their descriptors through the field
    monkeypatch.setattr(objective_code, "accepts_sparse_descriptors", lambda network: False)
    torch.manual_seed(5)
    dense = module.compute_losses(batch, epi_weight=0.25)
    assert len(calls) == 3 and set(sparse) == set(dense) == {"pk", "rp", "rel", "desc", "epi"}
    for name in dense:
        assert torch.allclose(sparse[name], dense[name], rtol=1e-4, atol=1e-6), name


def test_unknown_term_is_an_error() -> None:
    with pytest.raises(ValueError, match="unknown loss terms"):
        small_module(weights={"peak": 1.0})


def test_nonfinite_loss_skips_the_step_then_stops(batch: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    module = small_module(max_nonfinite_in_a_row=3)
    monkeypatch.setattr(module, "epi_weight", lambda: 0.0)
    monkeypatch.setattr(module, "log", lambda *a, **k: None)
    monkeypatch.setattr(module.terms["desc"], "forward", lambda ctx: torch.tensor(float("nan")))
    for step in range(2):
        before = [p.detach().clone() for p in module.parameters()]
        zero = module.training_step(batch, step)
        assert float(zero.detach()) == 0.0 and module.nonfinite.dropping
        zero.backward()
        module.on_after_backward()  # what Lightning calls next: no gradient, so the optimizer moves nothing
        assert all(p.grad is None for p in module.parameters())
        torch.optim.Adam(module.parameters(), lr=1.0).step()
        assert all(torch.equal(a, b) for a, b in zip(before, module.parameters()))
    with pytest.raises(RuntimeError, match="NaN or infinite for 3 steps in a row"):
        module.training_step(batch, 2)
    assert module.nonfinite_steps == 3


def _fit_args(tiny_data: dict, runs: Path, *extra: str) -> list[str]:
    return ["--config", "tiny", "--runs_dir", str(runs), "--wandb.enabled", "false",
            "--data.robotic_root", str(tiny_data["robotic"]), "--data.invivo_root", str(tiny_data["invivo"]),
            *extra]


@pytest.mark.slow
def test_fast_dev_run_through_the_cli(tiny_data: dict, tmp_path: Path) -> None:
    from lightning.pytorch import Callback

    from hykey_lit.fit import run_fit

    class Count(Callback):
        def __init__(self) -> None:
            self.train: list[float] = []
            self.val = 0

        def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx) -> None:  # noqa: ANN001
            self.train.append(float(outputs["loss"]))

        def on_validation_batch_end(self, *args: object, **kwargs: object) -> None:
            self.val += 1

    counter = Count()
    outcome = run_fit(_fit_args(tiny_data, tmp_path, "--trainer.fast_dev_run", "true"), callbacks=[counter],
                      announce=False)
    # one training batch with a finite loss and one validation batch, no test after a fast dev run
    assert len(counter.train) == 1 and all(torch.isfinite(torch.tensor(counter.train)))
    assert counter.val == 1 and outcome.test_results is None


@pytest.mark.slow
def test_weight_zero_is_absent_from_the_logs(tiny_data: dict, tmp_path: Path) -> None:
    fit_main(_fit_args(tiny_data, tmp_path, "--model.weights", "{rp: 0.0}", "--test", "false"))
    with open(tmp_path / "tiny" / "csv" / "metrics.csv") as f:
        columns = next(csv.reader(f))
    assert "train/loss/desc" in columns and "train/loss/epi" in columns
    assert "train/loss/rp" not in columns
    assert "val/score" in columns


@pytest.mark.slow
def test_resume_from_last_checkpoint_continues_the_step_count(tiny_data: dict, tmp_path: Path) -> None:
    fit_main(_fit_args(tiny_data, tmp_path, "--test", "false"))
    last = tmp_path / "tiny" / "checkpoints" / "last.ckpt"
    first = torch.load(last, weights_only=False)
    steps = first["global_step"]
    assert steps > 0
    fit_main(_fit_args(tiny_data, tmp_path, "--test", "false", "--trainer.max_epochs", "2", "--ckpt_path", "last"))
    second = torch.load(last, weights_only=False)
    assert second["global_step"] == 2 * steps and second["epoch"] == 1
    # the first attempt's CSV log is kept beside the resumed one
    with open(tmp_path / "tiny" / "csv" / "metrics.part1.csv") as f:
        assert "val/score" in next(csv.reader(f))


@pytest.mark.slow
def test_checkpoint_rebuilds_the_module(tiny_data: dict, tmp_path: Path) -> None:
    results = fit_main(_fit_args(tiny_data, tmp_path))
    assert results is not None and "test/score" in results and "test/pose/maa@10" in results
    best = sorted((tmp_path / "tiny" / "checkpoints").glob("epoch*.ckpt"))[0]
    module = HyKeyLitModule.from_checkpoint(str(best))
    assert isinstance(module.network, HyKeyNet) and module.network.dim == 8
    table = (tmp_path / "tiny" / "test_metrics.md").read_text()
    # one unit (percent), aligned columns
    assert f"{100 * results['test/score']:.2f} % |" in table
    assert f"{100 * results['test/planar/rep_auc']:.2f} % |" in table
    assert len({len(line) for line in table.splitlines() if line.startswith('|')}) == 1
    assert table.rstrip().endswith('pose by opencv at 1 px')
    # every test pair is kept, and resampling them gives the table's numbers back
    with open(tmp_path / "tiny" / "test_pairs.csv") as f:
        pairs = list(csv.DictReader(f))
    planar = [float(r["mma@3"]) for r in pairs if r["kind"] == "planar"]
    pose = [float(r["error_deg"]) for r in pairs if r["kind"] == "pose"]
    assert len(planar) == results["test/planar/pairs"] and len(pose) == results["test/pose/pairs"] > 0
    assert sum(planar) / len(planar) == pytest.approx(results["test/planar/mma@3"])
    assert sum(e <= 10 for e in pose) / len(pose) == pytest.approx(results["test/pose/maa@10"])
    # the rebuilt module gives the same weights as the checkpoint's state dict
    state = torch.load(best, weights_only=False)["state_dict"]
    assert all(torch.equal(v, state[k]) for k, v in module.state_dict().items())


def _bf16_rounded(outputs: dict) -> dict:
    return {k: v.bfloat16().float() if v.is_floating_point() else v for k, v in outputs.items()}


def test_losses_run_in_float32_under_bf16_autocast(batch: dict) -> None:
    """The precision policy: network outputs as bf16-mixed gives them (bf16), the losses computed from them in
    float32 equal the float32 losses of the same (bf16-representable) outputs."""
    module = small_module(weights={"epi": 0.25})
    views = [batch["image0"], batch["image1"], batch["image2"]]
    with torch.no_grad():
        outputs = module.network(torch.cat(views))
    parts = objective_code._split(_bf16_rounded(outputs), [v.shape[0] for v in views])
    torch.manual_seed(5)  # the same random points in both
    reference = module.losses_from_outputs(batch, parts, epi_weight=0.25)
    torch.manual_seed(5)
    bf16_parts = [{k: v.bfloat16() if v.is_floating_point() else v for k, v in p.items()} for p in parts]
    with torch.autocast("cpu", dtype=torch.bfloat16):
        mixed = module.losses_from_outputs(batch, bf16_parts, epi_weight=0.25)
    assert set(mixed) == set(reference) == {"pk", "rp", "rel", "desc", "epi"}
    for name, value in mixed.items():
        assert value.dtype == torch.float32, name
        assert value.item() == pytest.approx(reference[name].item(), rel=1e-6, abs=1e-7), name


def test_compile_flag_compiles_the_network_in_place(monkeypatch: pytest.MonkeyPatch) -> None:
    """``model.compile`` compiles the network itself (``nn.Module.compile``), not a wrapper around it, so that
    checkpoints keep the network's own keys and load into an uncompiled module."""
    compiled: list[torch.nn.Module] = []
    monkeypatch.setattr(torch.nn.Module, "compile", lambda self, *a, **k: compiled.append(self))
    module = small_module(compile=True)
    assert compiled == [module.network]
    plain = small_module()
    assert list(module.state_dict()) == list(plain.state_dict())
    plain.load_state_dict(module.state_dict())
    assert small_module(compile=False) is not None and len(compiled) == 1


@pytest.mark.slow
def test_two_process_fit_survives_a_nan_on_one_rank(tiny_data: dict, tmp_path: Path) -> None:
    """DDP (gloo, 2 CPU processes): rank 1's loss is NaN at step 1. Both ranks skip that step together and
    finish, their weights are identical, and the validation numbers equal a 1-process validation of the saved
    weights on the same data."""
    import subprocess
    import sys

    from lightning.pytorch import Trainer

    script = Path(__file__).parent / "_ddp_fit.py"
    done = subprocess.run([sys.executable, str(script), str(tmp_path), str(tiny_data["robotic"]),
                           str(tiny_data["invivo"])], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    ranks = [torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1)]
    assert [r["world_size"] for r in ranks] == [2, 2] and [r["global_step"] for r in ranks] == [3, 3]
    assert [r["nonfinite_steps"] for r in ranks] == [1, 1]  # skipped on both ranks, not on rank 1 alone
    for name, value in ranks[0]["parameters"].items():
        assert torch.equal(value, ranks[1]["parameters"][name]), name
    assert all(torch.isfinite(v).all() for v in ranks[0]["parameters"].values())

    module = HyKeyLitModule.from_checkpoint(str(tmp_path / "ddp" / "checkpoints" / "last.ckpt"))
    dm = HyKeyDataModule(robotic_root=str(tiny_data["robotic"]), invivo_root=str(tiny_data["invivo"]), batch_size=4,
                         val_frames=4, partner_stride=2, partner_max_offset=6, eval_partner_offset=3, num_workers=0)
    trainer = Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False,
                      enable_model_summary=False)
    trainer.validate(module, datamodule=dm, verbose=False)
    single = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    two = ranks[0]["val"]
    assert "val/planar/mma@3" in single and set(single) == set(two)
    for key in single:
        assert two[key] == pytest.approx(single[key], abs=1e-9), key


def test_gpu_profile_sets_precision_cudnn_and_matmul(monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.configs import packaged_config
    from hykey_lit.training.profiles import apply_profile

    monkeypatch.setattr(torch.backends.cudnn, "benchmark", False)
    before = torch.get_float32_matmul_precision()
    try:
        config: dict = {"precision": None}
        apply_profile("gpu", config)
        assert config["precision"] == "bf16-mixed" and torch.backends.cudnn.benchmark
        assert torch.get_float32_matmul_precision() == "high"
        explicit = {"precision": "32-true"}
        apply_profile("gpu", explicit)
        assert explicit["precision"] == "32-true"  # a precision the config names wins over the profile's
        with pytest.raises(ConfigError, match="profiles are"):
            apply_profile("tpu", {})
    finally:
        torch.set_float32_matmul_precision(before)
    import yaml

    assert yaml.safe_load(Path(packaged_config("paper")).read_text())["profile"] == "gpu"


@pytest.mark.slow
def test_resume_from_an_epoch_end_checkpoint_is_exact(tiny_data: dict, tmp_path: Path) -> None:
    """Two epochs in one go, and one epoch then a resume from its last.ckpt: the same weights, bit for bit."""
    extra = ("--test", "false", "--data.frames_per_epoch", "8")
    fit_main(_fit_args(tiny_data, tmp_path / "straight", *extra, "--trainer.max_epochs", "2"))
    fit_main(_fit_args(tiny_data, tmp_path / "resumed", *extra, "--trainer.max_epochs", "1"))
    fit_main(_fit_args(tiny_data, tmp_path / "resumed", *extra, "--trainer.max_epochs", "2", "--ckpt_path", "last"))
    straight = torch.load(tmp_path / "straight" / "tiny" / "checkpoints" / "last.ckpt", weights_only=False)
    resumed = torch.load(tmp_path / "resumed" / "tiny" / "checkpoints" / "last.ckpt", weights_only=False)
    assert straight["global_step"] == resumed["global_step"] == 4
    for key, value in straight["state_dict"].items():
        assert torch.equal(value, resumed["state_dict"][key]), key


@pytest.mark.parametrize("errors, maa10", [([2.0, 4.0, 30.0, 180.0], 0.5), ([180.0] * 4, 0.0)])
def test_val_score_is_the_mean_of_the_planar_metrics_and_pose_maa(monkeypatch: pytest.MonkeyPatch, errors: list,
                                                                  maa10: float) -> None:
    """val/score (the checkpoint monitor) = mean(Rep@3, MS@3, MMA@3, MHA@3, mAA@10), failures counted."""
    import numpy as np

    from hykey_lit.metrics import PlanarMetrics, PoseMetrics

    module = small_module()
    monkeypatch.setattr(module, "log_dict", lambda *a, **k: None)
    planar, pose = PlanarMetrics(), PoseMetrics()
    result = {"rep": np.full(5, 0.6), "ms": np.full(5, 0.4), "mma": np.full(5, 0.9), "mha": np.full(5, 0.75),
              "matches": np.array([10]), "corner_error": np.array([1.0])}
    planar.update_pair(result)
    pose.update(errors)
    values = module._log_metrics("val", planar, pose)
    assert values["val/pose/maa@10"] == maa10
    assert values["val/score"] == pytest.approx((0.6 + 0.4 + 0.9 + 0.75 + maa10) / 5)
    planar.update_pair(result)  # without real pairs the score is the planar mean alone
    assert module._log_metrics("val", planar, PoseMetrics())["val/score"] == pytest.approx((0.6 + 0.4 + 0.9 + 0.75) / 4)


@pytest.mark.slow
def test_a_second_run_under_the_same_name_refuses_or_replaces(tiny_data: dict, tmp_path: Path) -> None:
    fit_main(_fit_args(tiny_data, tmp_path, "--test", "false"))
    first = sorted(p.name for p in (tmp_path / "tiny" / "checkpoints").glob("*.ckpt"))
    with pytest.raises(ConfigError, match="holds an earlier run.*--ckpt_path last.*--overwrite true"):
        fit_main(_fit_args(tiny_data, tmp_path, "--test", "false"))
    assert sorted(p.name for p in (tmp_path / "tiny" / "checkpoints").glob("*.ckpt")) == first  # untouched
    fit_main(_fit_args(tiny_data, tmp_path, "--test", "false", "--overwrite", "true", "--seed_everything", "7"))
    assert not (tmp_path / "tiny" / "csv" / "metrics.part1.csv").exists()  # nothing of the first run is left


def test_an_unwritable_run_folder_is_one_line(tiny_data: dict, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(OSError, match="cannot write the run folder"):
        fit_main(_fit_args(tiny_data, blocker, "--test", "false"))


@pytest.mark.slow
def test_bad_checkpoints_are_one_line_naming_the_file(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.evaluate import main as evaluate_main
    from hykey_lit.training import CheckpointError, read_checkpoint

    fit_main(_fit_args(tiny_data, tmp_path / "runs", "--test", "false"))
    good = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    truncated = tmp_path / "truncated.ckpt"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    text = tmp_path / "notes.ckpt"
    text.write_text("not a checkpoint")
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    for path, message in ((truncated, "not a readable PyTorch checkpoint"), (text, "not a readable PyTorch"),
                          (foreign, "not a checkpoint of python -m hykey_lit.fit"),
                          (tmp_path / "missing.ckpt", "no such checkpoint file")):
        with pytest.raises(CheckpointError, match=message):
            read_checkpoint(path)
        with pytest.raises(CheckpointError, match=f"{path}: {message}"):
            evaluate_main(["--detector", str(path), "--data", str(tiny_data["robotic"]), "--out", str(tmp_path / "e")])
    edited = torch.load(good, weights_only=False)
    edited["state_dict"]["network.out_conv.weight"] = torch.zeros(3, 3)
    bad_weights = tmp_path / "edited.ckpt"
    torch.save(edited, bad_weights)
    with pytest.raises(CheckpointError, match="do not fit the network it names"):
        HyKeyLitModule.from_checkpoint(str(bad_weights))
    # resuming a run with another network's checkpoint: one line, before Lightning's page of size mismatches
    with pytest.raises(CheckpointError, match="is not this run's"):
        fit_main(_fit_args(tiny_data, tmp_path / "other", "--test", "false", "--ckpt_path", str(good),
                           "--model.network.init_args.dim", "16"))
    with pytest.raises(CheckpointError, match="--ckpt_path: .*truncated.ckpt: not a readable"):
        fit_main(_fit_args(tiny_data, tmp_path / "other", "--test", "false", "--ckpt_path", str(truncated)))
    with pytest.raises(CheckpointError, match=".*notes.ckpt: not a readable"):
        fit_main(_fit_args(tiny_data, tmp_path / "other", "--test", "false", "--model.init_from", str(text)))


FULL_DISK = """
import json, os, sys, torch
from hykey_lit.atomic import AtomicCheckpointIO
folder = sys.argv[1]
io = AtomicCheckpointIO()
io.save_checkpoint({"state_dict": {"w": torch.zeros(10)}}, folder + "/last.ckpt")  # fits
error = None
try:
    io.save_checkpoint({"state_dict": {"w": torch.zeros(200_000)}}, folder + "/last.ckpt")  # 800 kB: does not
except OSError as err:
    error = err.strerror
kept = torch.load(folder + "/last.ckpt")["state_dict"]["w"].numel()
print(json.dumps({"error": error, "files": sorted(os.listdir(folder)), "kept": kept}))
"""


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("unshare") is None, reason="needs unshare (util-linux) for a small tmpfs")
def test_a_checkpoint_write_on_a_full_disk_leaves_the_previous_file_whole(tmp_path: Path) -> None:
    """On a 256 kB tmpfs (a user-namespace mount, no root needed) the second, larger checkpoint cannot be
    written: the error reaches the caller and the earlier checkpoint stays as it was, with no partial file."""
    disk, script = tmp_path / "disk", tmp_path / "full_disk.py"
    disk.mkdir()
    script.write_text(FULL_DISK)
    command = f"mount -t tmpfs -o size=256k tmpfs {disk} && {sys.executable} {script} {disk}"
    done = subprocess.run(["unshare", "-rm", "sh", "-c", command], capture_output=True, text=True, timeout=120)
    if done.returncode and "mount" in done.stderr:
        pytest.skip(f"no user-namespace tmpfs here: {done.stderr.strip()[:200]}")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result == {"error": "No space left on device", "files": ["last.ckpt"], "kept": 10}


@pytest.mark.parametrize("setting, message", [
    (("--model.weights", "{pk: 0, rp: 0, rel: 0, desc: 0, epi: 0}"), "model.weights: every loss weight is 0"),
    (("--model.weights", "{rp: -1}"), "model.weights: weights must be >= 0"),
    (("--data.frames_per_epoch", "0"), "data.frames_per_epoch: must be > 0"),
    (("--data.val_frames", "-2"), "data.val_frames: must be > 0"),
    (("--model.epi_warmup_epochs", "-1"), "model.epi_warmup_epochs: must be >= 0"),
    (("--model.gt_threshold", "-5"), "model.gt_threshold: must be > 0"),
])
def test_settings_that_cannot_be_meant_are_refused_with_their_key(tiny_data: dict, tmp_path: Path,
                                                                  setting: tuple, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        fit_main(_fit_args(tiny_data, tmp_path, *setting))
    assert not (tmp_path / "tiny").exists()  # refused before anything is written


def test_evaluate_refuses_a_zero_step(capsys: pytest.CaptureFixture) -> None:
    from hykey_lit.evaluate import main as evaluate_main

    with pytest.raises(SystemExit):
        evaluate_main(["--detector", "sift", "--data", ".", "--step", "0"])
    assert "--step: must be >= 1, got 0" in capsys.readouterr().err


def test_training_figures_draw_the_planar_and_the_real_pair(batch: dict) -> None:
    from hykey_lit.training.figures import training_figures

    module = small_module()
    with torch.no_grad():
        figures = training_figures(module.network.eval(), batch, 32)
    assert set(figures) == {"matches_planar", "scores", "matches_real"}
    for image in figures.values():
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3 and image.shape[0] > 10


@pytest.mark.slow
def test_last_ckpt_is_the_final_state_when_the_last_epoch_is_not_among_the_best(tiny_data: dict,
                                                                                 tmp_path: Path) -> None:
    """A score that falls every epoch, one checkpoint kept: Lightning alone would leave last.ckpt at epoch 0."""
    from lightning.pytorch import Callback

    from hykey_lit.fit import run_fit

    class FallingScore(Callback):  # runs before the checkpoint callback, which Lightning puts last
        def on_validation_end(self, trainer, module) -> None:  # noqa: ANN001
            trainer.callback_metrics["val/score"] = torch.tensor(1.0 - 0.1 * trainer.current_epoch)

    run_fit(_fit_args(tiny_data, tmp_path, "--test", "false", "--trainer.max_epochs", "3",
                      "--checkpoint.save_top_k", "1"), callbacks=[FallingScore()], announce=False)
    folder = tmp_path / "tiny" / "checkpoints"
    assert sorted(p.name for p in folder.iterdir()) == ["epoch000-score1.0000.ckpt", "last.ckpt"]
    last = torch.load(folder / "last.ckpt", weights_only=False)
    best = torch.load(folder / "epoch000-score1.0000.ckpt", weights_only=False)
    assert last["epoch"] == 2 and last["global_step"] == 3 * best["global_step"]
