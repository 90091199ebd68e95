"""One spelling of every option across the commands: the checkpoint is ``--checkpoint`` in each, and the former
spellings still work with a notice."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hykey_lit.models import HyKeyNet

COMMANDS = ("evaluate", "infer", "track", "export")


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_takes_the_checkpoint_as_the_same_option(command: str) -> None:
    done = subprocess.run([sys.executable, "-m", f"hykey_lit.{command}", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "--checkpoint CHECKPOINT" in done.stdout
    assert "a checkpoint file or folder (fit's or the release's)" in " ".join(done.stdout.split())


def _checkpoint(path: Path) -> Path:
    from hykey_lit.checkpoints import network_spec

    net = HyKeyNet(channels=(4, 8, 8), dim=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network_spec": network_spec(net)}}, path)
    return path


def test_the_former_spellings_work_with_a_notice(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from hykey_lit.evaluation.detectors import detector_option
    from hykey_lit.export import main as export

    ckpt = _checkpoint(tmp_path / "run" / "checkpoints" / "epoch001-score0.5000.ckpt")
    assert detector_option(None, str(ckpt), "evaluate") == str(ckpt)
    assert "a checkpoint is given with --checkpoint" in capsys.readouterr().out
    assert detector_option(None, "sift", "evaluate") == "sift" and capsys.readouterr().out == ""
    assert detector_option(str(ckpt), None, "track") == str(ckpt) and capsys.readouterr().out == ""
    new = export(["--checkpoint", str(ckpt), "--to", "reference", str(tmp_path / "a")])
    assert "notice" not in capsys.readouterr().out
    old = export([str(ckpt), "--to", "reference", str(tmp_path / "b")])
    assert "the checkpoint is given with --checkpoint" in capsys.readouterr().out
    assert new.relative_to(tmp_path / "a") == old.relative_to(tmp_path / "b")
    with pytest.raises(SystemExit):
        export(["--to", "reference", str(tmp_path / "c")])  # the folder alone: which checkpoint?


def test_a_runs_checkpoint_folder_is_labelled_by_its_run_and_the_file_it_chose(tmp_path: Path) -> None:
    from hykey_lit.evaluation import make_detector

    run = tmp_path / "demo" / "checkpoints"
    _checkpoint(run / "epoch001-score0.5000.ckpt")
    _checkpoint(run / "epoch003-score0.6100.ckpt")
    _checkpoint(run / "last.ckpt")
    assert make_detector(str(run), 64).name == "demo-epoch003-score0.6100"
    assert make_detector(str(run / "last.ckpt"), 64).name == "demo-last"


def test_load_detector_refuses_an_argument_it_does_not_take(tmp_path: Path) -> None:
    from hykey_lit import load_detector

    ckpt = _checkpoint(tmp_path / "a.ckpt")
    assert load_detector(ckpt, top_k=12).top_k == 12
    with pytest.raises(TypeError, match="topk"):
        load_detector(ckpt, topk=12)  # a misspelling is never swallowed


@pytest.mark.parametrize("module", ["convert", "sweep", "synth", "data.stats", "data.convert"])
def test_every_command_still_runs_under_its_module_name(module: str) -> None:
    done = subprocess.run([sys.executable, "-m", f"hykey_lit.{module}", "--help"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and done.stdout.startswith("usage: python -m hykey_lit."), done.stderr
