"""`model.input`: what the network sees of the cube (16 bands, pseudo-RGB, band mean, a band subset)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hykey_lit import HyKeyNet
from hykey_lit.config_checks import ConfigError
from hykey_lit.data import open_scene
from hykey_lit.models import HSAlikeNet, intensity_mask
from hykey_lit.models.spectral_input import SpectralInput, input_channels, parse_input
from hykey_lit.training import HyKeyLitModule


def test_input_names_parse_to_channels_and_bad_ones_are_config_errors() -> None:
    assert [input_channels(k) for k in ("hsi", "rgb", "mean", "bands=0,2,4,6,8,10,12,14")] == [16, 3, 1, 8]
    assert parse_input("bands=[5, 1]") == ("bands", (1, 5))
    for bad, message in (("grey", "choose one of"), ("bands=16", "0-15"), ("bands=1,1", "distinct"),
                         ("bands=a", "band indices")):
        with pytest.raises(ConfigError, match=message):
            HyKeyLitModule(network=HyKeyNet(channels=(4, 8, 8), dim=8), input=bad)


def test_the_camera_input_sees_the_stacked_rgb_frame_and_keeps_the_cubes_mask() -> None:
    torch.manual_seed(0)
    net = HyKeyLitModule(network=HyKeyNet(channels=(4, 8, 8), dim=8), input="camera").network.eval()
    assert net.bands == 3 and input_channels("camera") == 3
    cube, rgb = torch.rand(1, 16, 36, 44) * 0.5 + 0.2, torch.rand(1, 3, 36, 44)
    cube[:, :, :5] = 0.0
    rgb[:, :, -6:] = 0.0  # black in the RGB frame but valid in the cube: the cube's mask decides
    with torch.no_grad():
        out = net(torch.cat([cube, rgb], 1))
        other_bands = net(torch.cat([cube * 1.2, rgb], 1))  # the same mask, other band values
        other_rgb = net(torch.cat([cube, rgb.flip(-1)], 1))
    assert torch.equal(out["valid"], intensity_mask(cube)) and out["valid"][..., -6:, :].all()
    assert torch.equal(out["scores"], other_bands["scores"])  # the network reads the camera frame only
    assert not torch.equal(out["scores"], other_rgb["scores"])
    with pytest.raises(ValueError, match="built for 19 bands"):
        net(cube)


@pytest.mark.parametrize("kind", ["rgb", "mean", "bands=0,2,4,6,8,10,12,14"])
def test_each_input_builds_its_network_and_keeps_the_cubes_mask(kind: str) -> None:
    torch.manual_seed(0)
    module = HyKeyLitModule(network=HyKeyNet(channels=(4, 8, 8), dim=8), input=kind).eval()
    net = module.network
    assert net.bands == input_channels(kind) and net.stages[0].units[0].conv.in_channels == 1
    x = torch.rand(2, 16, 36, 44) * 0.9
    x[:, :, :5] = 0.0  # outside the field of view: invalid in the cube, whatever the view makes of it
    with torch.no_grad():
        net.implementation = "plain"
        plain = net(x)
        net.implementation = "cpu"
        cpu = net(x)
    torch.testing.assert_close(cpu["scores"], plain["scores"], atol=1e-5, rtol=1e-4)
    assert torch.equal(plain["valid"], intensity_mask(x, net.mask_min, net.mask_max))
    # the view is what the first layer sees: the network's own layers on the view's output give the same maps
    view = net.view(x)
    assert view.shape[1] == input_channels(kind)
    bare = HyKeyNet(bands=input_channels(kind), channels=(4, 8, 8), dim=8, implementation="plain").eval()
    bare.load_state_dict({k: v for k, v in net.state_dict().items() if not k.startswith("input_view.")})
    with torch.no_grad():
        logits, _ = bare.dense(torch.nn.functional.pad(view, (0, -44 % 32, 0, -36 % 32)))
    torch.testing.assert_close(plain["scores"], logits[..., :36, :44].sigmoid() * plain["valid"], atol=1e-5,
                               rtol=1e-4)
    with pytest.raises(ValueError, match="built for 16 bands"):
        net(x[:, :3])
    # the 2D baselines take the same views
    alike = HyKeyLitModule(network=HSAlikeNet(channels=(4, 4, 8, 8), dim=8), input=kind).network
    assert alike.bands == input_channels(kind) and alike(x)["scores"].shape == (2, 1, 36, 44)


def test_pseudo_rgb_view_follows_the_generators_cie_rendering(tiny_data: dict) -> None:
    """The rgb view of the cube against the generator's RGB camera (CIE 1931 from the true spectra, through the
    second camera, registered to the cube): the same image up to exposure, channel by channel (measured on these
    frames: r = 0.88-0.96 / 0.91-0.95 / 0.89-0.94; the unregularised band-to-XYZ map gave r = 0.0 for red: its
    +-50 coefficients amplify the sensor noise)."""
    scene_dir = sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0]
    scene = open_scene(scene_dir)
    view = SpectralInput("rgb", scene.band_stats.lo, scene.band_stats.hi)
    for i in (0, 5):
        rgb = view(scene.cube(i)[None])[0].numpy()
        truth = scene.rgb(i).numpy().transpose(1, 2, 0).astype(np.float64)
        seen = (scene.depth(i) > 0) & (truth.max(axis=2) > 0)  # inside the registered RGB frame
        for c, least in enumerate((0.8, 0.9, 0.85)):
            r = np.corrcoef(rgb[c][seen], truth[..., c][seen])[0, 1]
            assert r > least, (i, c, r)
        # and it is a colour image, not three copies of one band
        assert np.corrcoef(rgb[0][seen], rgb[2][seen])[0, 1] < 0.99


@pytest.mark.slow
def test_an_rgb_model_trains_saves_and_evaluates_on_cubes(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.evaluation.detectors import make_detector
    from hykey_lit.fit import main as fit_main

    fit_main(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--wandb.enabled", "false", "--test", "false",
              "--model.input", "rgb", "--data.robotic_root", str(tiny_data["robotic"]),
              "--data.invivo_root", str(tiny_data["invivo"])])
    ckpt = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    module = HyKeyLitModule.from_checkpoint(str(ckpt))
    assert module.hparams.input == "rgb" and module.network.bands == 3
    stats = open_scene(sorted(Path(tiny_data["robotic"]).glob("K1_*"))[0]).band_stats
    np.testing.assert_allclose(module.network.view.band_hi.numpy(), stats.hi, rtol=1e-6)  # the data's stats
    detector = make_detector(str(ckpt), 32)
    cube = open_scene(sorted(Path(tiny_data["robotic"]).glob("K3_*"))[0]).cube(0)
    found = detector.detect([cube, cube])
    assert len(found) == 2 and 0 < len(found[0]["keypoints"]) <= 32


@pytest.mark.slow
def test_a_camera_model_trains_on_the_registered_rgb_frames_and_evaluates(tiny_data: dict, tmp_path: Path) -> None:
    """``model.input camera``: fit stacks the RGB camera's registered frames after the bands (data.with_rgb is
    set from model.input), and evaluate and infer stack them again for the checkpoint."""
    from hykey_lit.evaluate import main as evaluate_main
    from hykey_lit.fit import run_fit
    from hykey_lit.infer import main as infer_main

    outcome = run_fit(["--config", "tiny", "--runs_dir", str(tmp_path / "runs"), "--wandb.enabled", "false",
                       "--test", "false", "--model.input", "camera", "--data.robotic_root", str(tiny_data["robotic"]),
                       "--data.invivo_root", str(tiny_data["invivo"])], announce=False)
    assert outcome.config["data"]["with_rgb"] is True
    ckpt = tmp_path / "runs" / "tiny" / "checkpoints" / "last.ckpt"
    module = HyKeyLitModule.from_checkpoint(str(ckpt))
    assert module.hparams.input == "camera" and module.network.bands == 3 and module.network.view.input_bands == 19
    results = evaluate_main(["--detector", str(ckpt), "--data", str(tiny_data["robotic"]), "--step", "3",
                             "--top-k", "32", "--out", str(tmp_path / "eval"), "--no-figures"])
    assert results["tiny-last"]["overall"]["planar/pairs"] > 0
    scene = sorted(Path(tiny_data["robotic"]).glob("K3_*"))[0]
    drawn = infer_main(["--checkpoint", str(ckpt), "--scene", str(scene), "--out", str(tmp_path / "pair.png"),
                        "--top-k", "32"])
    assert drawn["keypoints0"] > 0
