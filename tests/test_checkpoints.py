"""Checkpoints of both layouts: the HyKey release's (read without its code, without running pickled code)
and fit's; choosing a file in a folder; init_from; export to the release's layout."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import pytest
import torch

from helpers import write_released_checkpoint, write_released_folder
from hykey_lit import HyKeyNet, load_detector
from hykey_lit.checkpoints import CheckpointError, find_checkpoint, read_checkpoint
from hykey_lit.checkpoints.pickle_guard import guarded_pickle_module
from hykey_lit.export import main as export_main
from hykey_lit.training import HyKeyLitModule

SMALL = {"channels": (8, 16, 32), "dim": 32}


def _network(seed: int = 3, **widths: object) -> HyKeyNet:
    torch.manual_seed(seed)
    net = HyKeyNet(**(widths or SMALL)).eval()
    with torch.no_grad():  # BN statistics that are not the initial ones, so that they must be loaded too
        for m in net.modules():
            if isinstance(m, (torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
                m.running_mean.uniform_(-0.1, 0.1)
                m.running_var.uniform_(0.5, 1.5)
                m.weight.uniform_(0.5, 1.5)
    return net


def _cube(seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.rand(16, 40, 72, generator=g) * 0.6 + 0.2


def test_a_released_file_is_refused_by_plain_loading_and_read_by_load_detector(tmp_path: Path) -> None:
    net = _network()
    path = write_released_checkpoint(tmp_path / "hykey.ckpt", net)
    with pytest.raises(pickle.UnpicklingError):
        torch.load(path, weights_only=True)
    with pytest.raises(ModuleNotFoundError, match="models"):  # the reference's module is not importable here
        torch.load(path, weights_only=False)
    detector = load_detector(path)
    assert detector.layout == "reference" and isinstance(detector.network, HyKeyNet)
    assert detector.network.init_args["channels"] == [8, 16, 32] and detector.network.dim == 32
    cube = _cube()
    with torch.no_grad():
        want = net(cube[None])
        got = detector.network(cube[None])
    assert torch.equal(want["scores"], got["scores"]) and torch.equal(want["descriptors"], got["descriptors"])
    found = detector.detect(cube, top_k=50)
    expected = net.detect(cube[None], 50)[0]
    assert found["keypoints"].shape == (len(expected["keypoints"]), 2)
    assert torch.equal(torch.from_numpy(found["keypoints"]), expected["keypoints"])
    # the stood-in scheduler is described, not run
    ckpt = read_checkpoint(path)
    assert "WarmupConstantSchedule" in repr(ckpt["hyper_parameters"]["lr_scheduler"])


def test_the_paper_widths_map_all_51_tensors_with_the_score_channel_last(tmp_path: Path) -> None:
    net = _network(channels=(32, 64, 128), dim=128)
    path = write_released_checkpoint(tmp_path / "paper.ckpt", net)
    state = read_checkpoint(path)["state_dict"]
    assert len(state) == 51
    assert tuple(state["encoder_blocks.0.blocks.0.conv.0.weight"].shape) == (32, 1, 3, 3, 3)
    assert tuple(state["conv_head.0.weight"].shape) == (128, 224, 3, 3)
    assert tuple(state["conv_head.3.weight"].shape) == (129, 128, 3, 3)
    loaded = load_detector(path).network
    assert sum(p.numel() for p in loaded.parameters()) == 1_266_465
    # the last output channel is the score logit: a bias on it alone moves the scores, not the descriptors
    with torch.no_grad():
        state["conv_head.3.bias"][-1] += 3.0
    torch.save({"state_dict": state, "hyper_parameters": {"c1": 32, "c2": 64, "c3": 128, "dim": 128}},
               tmp_path / "shifted.ckpt")
    shifted = load_detector(tmp_path / "shifted.ckpt").network
    x = _cube()[None]
    with torch.no_grad():
        a, b = loaded(x), shifted(x)
    assert torch.equal(a["descriptors"], b["descriptors"])
    assert (b["scores"][a["valid"]] > a["scores"][a["valid"]]).all()


def test_a_folder_gives_the_best_monitor_in_its_nested_names_else_the_newest(tmp_path: Path) -> None:
    best = write_released_folder(tmp_path / "checkpoints" / "hykey", _network(), monitors=(0.41, 0.63, 0.57))
    assert best.name == "mean=0.6300.ckpt" and best.parent.parent.name == "hykey-epoch=001-val"
    assert find_checkpoint(tmp_path / "checkpoints" / "hykey") == best
    assert load_detector(tmp_path / "checkpoints").path == best
    plain = tmp_path / "plain"
    for i, name in enumerate(("b.ckpt", "a.ckpt", "c.ckpt")):
        write_released_checkpoint(plain / name, _network())
        os.utime(plain / name, (1000 + i, 1000 + (10 if name == "a.ckpt" else i)))
    assert find_checkpoint(plain).name == "a.ckpt"
    (tmp_path / "empty" / "sub").mkdir(parents=True)
    with pytest.raises(CheckpointError, match="empty: no .ckpt file in the folder or below it"):
        find_checkpoint(tmp_path / "empty")
    with pytest.raises(CheckpointError, match="none: no such checkpoint file or folder"):
        load_detector(tmp_path / "none")


def test_init_from_a_released_file_loads_every_tensor_and_one_matching_none_is_an_error(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    source = _network(seed=7)
    path = write_released_checkpoint(tmp_path / "released.ckpt", source)
    module = HyKeyLitModule(network=HyKeyNet(**SMALL), init_from=str(path))
    assert "loaded 51 tensors" in capsys.readouterr().out
    for key, value in source.state_dict().items():
        assert torch.equal(module.network.state_dict()[key], value), key
    # the paper's widths against a small network: no tensor fits, never a fresh network
    with pytest.raises(CheckpointError, match="matches no tensor of this network"):
        HyKeyLitModule(network=HyKeyNet(channels=(32, 64, 128), dim=128), init_from=str(path))
    torch.save({"state_dict": {"encoder.weight": torch.zeros(3)}}, tmp_path / "other.ckpt")
    with pytest.raises(CheckpointError, match="none of its 1 names"):
        HyKeyLitModule(network=HyKeyNet(**SMALL), init_from=str(tmp_path / "other.ckpt"))


class _Payload:
    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self) -> tuple:
        return (os.system, (self.command,))


def test_a_pickle_that_would_run_code_is_refused_and_nothing_runs(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    state = {"encoder_blocks.0.blocks.0.conv.0.weight": torch.zeros(8, 1, 3, 3, 3)}
    path = tmp_path / "evil.ckpt"
    torch.save({"state_dict": state, "hyper_parameters": {"lr_scheduler": _Payload(f"touch {marker}")}}, path)
    with pytest.raises(CheckpointError, match=r"evil.ckpt: it names (posix|os)\.system, which could run code"):
        read_checkpoint(path)
    with pytest.raises(CheckpointError, match="could run code"):
        load_detector(path)
    assert not marker.exists()
    evaluated = tmp_path / "eval.ckpt"
    torch.save({"state_dict": state, "hyper_parameters": {"x": _Eval("open('x', 'w')")}}, evaluated)
    with pytest.raises(CheckpointError, match=r"builtins\.eval"):
        read_checkpoint(evaluated)


class _Eval:
    def __init__(self, code: str) -> None:
        self.code = code

    def __reduce__(self) -> tuple:
        return (eval, (self.code,))


def test_fit_checkpoints_and_released_ones_export_both_ways(tmp_path: Path) -> None:
    net = _network(seed=11)
    module = HyKeyLitModule(network=net)
    fit_ckpt = tmp_path / "fit.ckpt"
    torch.save({"state_dict": {f"network.{k}": v for k, v in module.network.state_dict().items()},
                "hyper_parameters": dict(module.hparams)}, fit_ckpt)
    out = export_main([str(fit_ckpt), "--to", "reference", str(tmp_path / "out" / "hykey.ckpt")])
    written = torch.load(out, weights_only=True)  # plain types only: anything reads it
    assert set(written) == {"epoch", "global_step", "pytorch-lightning_version", "state_dict", "hyper_parameters",
                            "hparams_name", "loops"}
    assert (written["hyper_parameters"]["c1"], written["hyper_parameters"]["dim"]) == (8, 32)
    want = load_detector(fit_ckpt).detect(_cube(1), top_k=40)
    got = load_detector(out).detect(_cube(1), top_k=40)
    assert load_detector(out).layout == "reference"
    for key in ("keypoints", "scores", "descriptors"):
        assert (want[key] == got[key]).all(), key
    assert not list((tmp_path / "out").glob(".*partial*"))
    with pytest.raises(CheckpointError, match=".*missing.ckpt: no such checkpoint"):
        export_main([str(tmp_path / "missing.ckpt"), "--to", "reference", str(tmp_path / "x.ckpt")])


def test_the_reference_export_is_the_releases_folder_and_its_yaml_rebuilds_the_widths(tmp_path: Path) -> None:
    """``--to reference FOLDER`` writes ``train_hykey.yaml`` and the checkpoint in its monitor's nested folders;
    the YAML alone (what the reference code reads) gives a network that takes the file's weights strictly."""
    import yaml

    from hykey_lit.checkpoints import reference_to_hykey

    net = _network(seed=12)
    module = HyKeyLitModule(network=net)
    fit_ckpt = tmp_path / "run" / "checkpoints" / "epoch004-score0.6851.ckpt"
    fit_ckpt.parent.mkdir(parents=True)
    torch.save({"epoch": 4, "state_dict": {f"network.{k}": v for k, v in module.network.state_dict().items()},
                "hyper_parameters": dict(module.hparams)}, fit_ckpt)
    folder = tmp_path / "export" / "hykey"
    written = export_main([str(fit_ckpt), "--to", "reference", str(folder)])
    assert written == folder / "hykey-epoch=004-val" / "metrics" / "mean=0.6851.ckpt"
    model = yaml.safe_load((folder / "train_hykey.yaml").read_text())["model"]
    assert model["model_name"] == "hykey" and model["input_channels"] == 16
    rebuilt = HyKeyNet(bands=model["input_channels"], channels=(model["c1"], model["c2"], model["c3"]),
                       dim=model["dim"], units_per_stage=model["num_blocks"])
    weights, unknown = reference_to_hykey(torch.load(written, weights_only=True)["state_dict"])
    assert not unknown
    rebuilt.load_state_dict(weights)  # strict: every width the YAML gives fits every weight
    assert (model["c1"], model["c2"], model["c3"], model["dim"]) == (8, 16, 32, 32)
    assert load_detector(folder).path == written  # the folder reads back as the release's does
    want = load_detector(fit_ckpt).detect(_cube(2), top_k=30)
    got = load_detector(folder).detect(_cube(2), top_k=30)
    assert all((want[k] == got[k]).all() for k in ("keypoints", "scores", "descriptors"))
    file_form = export_main([str(fit_ckpt), "--to", "reference", str(tmp_path / "single" / "hykey.ckpt")])
    assert file_form == tmp_path / "single" / "hykey.ckpt" and (tmp_path / "single" / "train_hykey.yaml").is_file()
    # a network with the full-resolution head is refused: the reference code cannot build it
    full = HyKeyLitModule(network=HyKeyNet(channels=(8, 16, 32), dim=32, full_resolution=True))
    full_ckpt = tmp_path / "full" / "checkpoints" / "epoch001-score0.5000.ckpt"
    full_ckpt.parent.mkdir(parents=True)
    torch.save({"epoch": 1, "state_dict": {f"network.{k}": v for k, v in full.network.state_dict().items()},
                "hyper_parameters": dict(full.hparams)}, full_ckpt)
    with pytest.raises(CheckpointError, match="departs from it \\(full_resolution: True\\)"):
        export_main([str(full_ckpt), "--to", "reference", str(tmp_path / "full-export")])
    assert not (tmp_path / "full-export").exists()
    assert load_detector(full_ckpt).network.full_resolution  # and it reads back as what it is


def test_harmless_unknown_objects_stand_in_and_are_described(tmp_path: Path) -> None:
    """A path or a numpy scalar in hyper_parameters (what other trainers pickle) is not refused: it becomes an
    inert stand-in, and the weights load."""
    import numpy as np

    net = _network()
    path = write_released_checkpoint(tmp_path / "r.ckpt", net)
    ckpt = torch.load(path, weights_only=False, pickle_module=guarded_pickle_module())
    ckpt["hyper_parameters"].pop("lr_scheduler")
    ckpt["hyper_parameters"].update(debug_dir=tmp_path / "debug", scale=np.float64(0.5))
    torch.save(ckpt, tmp_path / "extra.ckpt")
    hparams = read_checkpoint(tmp_path / "extra.ckpt")["hyper_parameters"]
    assert "PosixPath" in repr(hparams["debug_dir"]) and "not loaded" in repr(hparams["debug_dir"])
    assert load_detector(tmp_path / "extra.ckpt").network.dim == 32
