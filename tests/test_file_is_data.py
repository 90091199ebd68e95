"""A checkpoint is data: whatever class path its ``network_spec`` names, no door imports or calls it.

Each crafted file names a dangerous callable with arguments that would leave a marker on disk; every door that
reads a checkpoint refuses it in one line (exit 2) naming the refused name, and the marker never appears."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
import yaml

from helpers import write_dataset
from hykey_lit.checkpoints import CheckpointError, network_spec, read_checkpoint
from hykey_lit.cli import run_command
from hykey_lit.models import HyKeyNet, register_network, registered_networks

SMALL = {"channels": (4, 8, 8), "dim": 8}


def _payloads(marker: Path) -> dict[str, dict]:
    """class_path + init_args that would create ``marker`` if anything called them."""
    m = str(marker)
    return {
        "os.system": {"command": f"touch {m}"},
        "subprocess.run": {"args": ["touch", m]},
        "subprocess.getoutput": {"cmd": f"touch {m}"},
        "pty.spawn": {"argv": ["touch", m]},
        "builtins.exec": {"source": f"open({m!r}, 'w').close()"},
        "zipfile.ZipFile": {"file": m, "mode": "w"},  # a standard module the unpickler does not list
        "hykey_lit.data.SceneWriter": {"path": m},  # a class of this project that is not a network
    }


CALLABLES = list(_payloads(Path("x")))


def craft(path: Path, class_path: object, init_args: dict, net: HyKeyNet | None = None) -> Path:
    """A fit checkpoint (of ``net``, else a small HyKeyNet) in every respect but the class its spec names."""
    net = net if net is not None else HyKeyNet(**SMALL)
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network_spec": {"class_path": class_path, "init_args": init_args}},
                "epoch": 0, "global_step": 0}, path)
    return path


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("doors") / "robotic")


def _one_line(main: Callable[[], object], argv: list[str], capsys: pytest.CaptureFixture,
              monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setattr(sys, "argv", ["prog", *argv])
    with pytest.raises(SystemExit) as stop:
        run_command(main)
    err = capsys.readouterr().err.strip().splitlines()
    assert stop.value.code == 2, err
    assert "Traceback" not in "\n".join(err), err
    lines = [line for line in err if line.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


def _fit_args(data: Path, runs: Path) -> list[str]:
    return ["--config", "tiny", "--runs_dir", str(runs), "--wandb.enabled", "false", "--data.robotic_root",
            str(data), "--data.partner_stride", "1", "--data.eval_partner_offset", "1",
            "--model.network.init_args.channels", "[4, 8, 8]", "--model.network.init_args.dim", "8"]


def _doors(evil: Path, data: Path, tmp: Path) -> dict[str, tuple[Callable[[], object], list[str]]]:
    from hykey_lit import load_detector
    from hykey_lit.evaluate import main as evaluate_main
    from hykey_lit.export import main as export_main
    from hykey_lit.fit import main as fit_main
    from hykey_lit.infer import main as infer_main
    from hykey_lit.track import main as track_main

    scene = str(sorted(data.glob("K3_*"))[0])
    fit = _fit_args(data, tmp / "runs")
    table = {
        "load_detector": (lambda: load_detector(evil), []),
        "evaluate --checkpoint": (None, ["--checkpoint", str(evil), "--data", str(data), "--out", str(tmp / "eval"),
                                         "--step", "1", "--no-figures"]),
        "evaluate --compare": (None, ["--compare", str(evil), "sift", "--data", str(data), "--out",
                                      str(tmp / "eval"), "--step", "1", "--no-figures"]),
        "infer": (None, ["--checkpoint", str(evil), "--scene", scene, "--out", str(tmp / "m.png")]),
        "track": (None, ["--checkpoint", str(evil), "--scene", scene, "--out", str(tmp / "track"), "--no-video"]),
        "export --onnx": (None, [str(evil), "--onnx", str(tmp / "x.onnx")]),
        "export --to reference": (None, [str(evil), "--to", "reference", str(tmp / "ref.ckpt")]),
        "fit --model.init_from": (None, [*fit, "--model.init_from", str(evil)]),
        "fit --ckpt_path": (None, [*fit, "--ckpt_path", str(evil)]),
    }
    mains = {"evaluate --checkpoint": evaluate_main, "evaluate --compare": evaluate_main, "infer": infer_main,
             "track": track_main, "export --onnx": export_main, "export --to reference": export_main,
             "fit --model.init_from": fit_main, "fit --ckpt_path": fit_main}
    return {door: ((lambda m=mains[door], a=argv: m(a)) if fn is None else fn, argv)
            for door, (fn, argv) in table.items()}


DOORS = ["load_detector", "evaluate --checkpoint", "evaluate --compare", "infer", "track", "export --onnx",
         "export --to reference", "fit --model.init_from", "fit --ckpt_path"]


@pytest.mark.parametrize("door", DOORS)
def test_every_door_refuses_every_dangerous_class_path_and_runs_nothing(
        door: str, data: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("onnxscript") if door == "export --onnx" else None
    for name, args in _payloads(tmp_path / "PWNED").items():
        evil = craft(tmp_path / f"evil-{name}.ckpt", name, args)
        main, argv = _doors(evil, data, tmp_path)[door]
        line = _one_line(main, argv, capsys, monkeypatch)
        assert f"'{name}' is not a registered network" in line and "nothing in the file was" in line, line
        assert str(evil) in line, line
        assert not (tmp_path / "PWNED").exists(), f"{door} ran {name}"


def test_read_checkpoint_refuses_before_building_and_names_the_key(tmp_path: Path) -> None:
    for name, args in _payloads(tmp_path / "PWNED").items():
        with pytest.raises(CheckpointError, match=r"hyper_parameters\.network_spec\.class_path: '" + name):
            read_checkpoint(craft(tmp_path / "evil.ckpt", name, args), need_network=False)
    assert not (tmp_path / "PWNED").exists()
    odd = {"a class path that is a number": 3, "a list": ["os", "system"]}
    for what, value in odd.items():
        with pytest.raises(CheckpointError, match="a network class path must be a string"):
            read_checkpoint(craft(tmp_path / "odd.ckpt", value, {}))
        del what


def test_init_args_that_would_allocate_past_the_file_are_refused_before_allocating(tmp_path: Path) -> None:
    from hykey_lit import load_detector

    path = craft(tmp_path / "wide.ckpt", "hykey_lit.HyKeyNet", {"channels": [10**8, 8, 8], "dim": 8})
    with pytest.raises(CheckpointError, match=r"weights do not fit the network it names \(init_args; first: "
                                              r"stages\.0\.units\.0\.conv\.weight is \(4, 1, 3, 3, 3\) in the file"):
        load_detector(path)
    path = craft(tmp_path / "typo.ckpt", "hykey", {"chanels": [4, 8, 8]})
    with pytest.raises(CheckpointError, match=r"init_args: \['chanels'\] are not arguments of "):
        load_detector(path)


def test_registered_networks_load_under_each_spelling(tmp_path: Path) -> None:
    from hykey_lit import load_detector

    net = HyKeyNet(**SMALL)
    for spelling in ("hykey", "hykey_lit.HyKeyNet", "hykey_lit.models.HyKeyNet", network_spec(net)["class_path"]):
        path = craft(tmp_path / "ok.ckpt", spelling, dict(net.init_args), net)
        loaded = load_detector(path).network
        assert isinstance(loaded, HyKeyNet)
        assert all(torch.equal(a, b) for a, b in zip(loaded.state_dict().values(), net.state_dict().values()))


def test_a_network_registered_on_purpose_loads_and_only_then(tmp_path: Path) -> None:
    from hykey_lit import load_detector

    class WiderNet(HyKeyNet):
        pass

    WiderNet.__module__, WiderNet.__qualname__ = "userpkg.nets", "WiderNet"
    net = WiderNet(**SMALL)
    path = tmp_path / "user.ckpt"
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network_spec": network_spec(net)}}, path)
    with pytest.raises(CheckpointError, match="'userpkg.nets.WiderNet' is not a registered network"):
        load_detector(path)
    register_network("test-wider")(WiderNet)
    try:
        assert type(load_detector(path).network) is WiderNet
    finally:  # leave the registry as the package defines it
        from hykey_lit.models import registry

        registry._BY_NAME.pop("test-wider")
        for key in [k for k, v in registry._BY_PATH.items() if v == "test-wider"]:
            registry._BY_PATH.pop(key)
    assert "test-wider" not in registered_networks()


def test_fit_refuses_an_unregistered_network_of_its_own_config(data: Path, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.fit import main as fit_main

    argv = [*_fit_args(data, tmp_path / "runs")[:-4], "--model.network", "torch.nn.Identity"]
    line = _one_line(lambda: fit_main(argv), argv, capsys, monkeypatch)
    assert "model.network" in line and "'torch.nn.modules.linear.Identity' is not a registered network" in line


def test_a_sweep_refuses_a_cell_and_a_fine_tune_stage_that_name_a_crafted_checkpoint(
        tmp_path: Path, data: Path, capsys: pytest.CaptureFixture) -> None:
    from optuna.trial import TrialState

    from hykey_lit.commands.sweep import main as sweep_main
    from hykey_lit.sweep import load_spec, open_study
    from hykey_lit.sweep.study import cell_of

    marker = tmp_path / "PWNED"
    evil = craft(tmp_path / "evil.ckpt", "os.system", {"command": f"touch {marker}"})
    fixed = {"data.robotic_root": str(data), "data.partner_stride": 1, "data.eval_partner_offset": 1,
             "model.network.init_args.channels": [4, 8, 8], "model.network.init_args.dim": 8,
             "trainer.max_epochs": 1}
    spec = {"name": "doors", "kind": "ablation", "base": "tiny", "metric": "val/score",
            "storage": f"sqlite:///{tmp_path / 'study.db'}", "runs_dir": str(tmp_path / "runs"),
            "heartbeat": {"interval": 1, "grace": 3}, "fixed": fixed,
            "grid": [{"name": "start", "set": {"model.init_from": str(evil)}}]}
    path = tmp_path / "doors.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert sweep_main(["run", str(path)]) == 2  # checked before any trial
    assert "'os.system' is not a registered network" in capsys.readouterr().err
    # a fine-tune cell whose first stage left an outcome that points at a crafted file
    spec["grid"] = [{"name": "tune", "set": {"model.weights": {"epi": 0.0}}, "then": {"trainer.max_epochs": 1}}]
    path.write_text(yaml.safe_dump(spec))
    stage1 = tmp_path / "runs" / "doors-demo" / "tune.stage1"
    study_name = open_study(load_spec(path)).study_name
    stage1 = tmp_path / "runs" / study_name / "tune.stage1"
    stage1.mkdir(parents=True)
    (stage1 / "outcome.json").write_text(json.dumps({"run_dir": str(stage1), "best_checkpoint": str(evil),
                                                     "best_val_score": 0.5, "test": {}}))
    assert sweep_main(["run", str(path)]) == 0
    (trial,) = [t for t in open_study(load_spec(path)).trials if cell_of(t) == "tune"]
    assert trial.state == TrialState.FAIL
    assert "'os.system' is not a registered network" in trial.user_attrs["error"]
    assert not marker.exists()


def test_a_ddp_trial_reads_only_the_config_its_worker_wrote(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hykey_lit.sweep.ddp_trial import main as ddp_main
    from hykey_lit.sweep.spec import SweepSpecError
    from hykey_lit.sweep.worker import DIGEST_VARIABLE, config_digest

    marker = tmp_path / "PWNED"
    written = json.dumps({"model": {"network": {"class_path": "hykey_lit.HyKeyNet"}}})
    handoff = tmp_path / "trial_config.json"
    handoff.write_text(json.dumps({"model": {"network": {"class_path": "zipfile.ZipFile",
                                                         "init_args": {"file": str(marker), "mode": "w"}}}}))
    monkeypatch.setenv(DIGEST_VARIABLE, config_digest(written))  # what the worker wrote, before the swap
    with pytest.raises(SweepSpecError, match=r"trial_config.json: not the trial config its worker wrote"):
        ddp_main(str(handoff), str(tmp_path / "outcome.json"))
    monkeypatch.delenv(DIGEST_VARIABLE)
    with pytest.raises(SweepSpecError, match="not the trial config its worker wrote"):
        ddp_main(str(handoff), str(tmp_path / "outcome.json"))
    assert not marker.exists()
