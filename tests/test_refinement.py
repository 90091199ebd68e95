"""The learned keypoint refinement (``models/refinement.py``, ``losses/refinement.py``): off it is the detector's
keypoints bit for bit, it trains without touching the detector, and it can learn sub-pixel placement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from helpers import gaussian_blobs
from hykey_lit import HyKeyNet
from hykey_lit.geometry import warp_points
from hykey_lit.losses.context import LossContext
from hykey_lit.losses.keypoints import KeypointSet
from hykey_lit.losses.refinement import planar_refinement_loss
from hykey_lit.models.refinement import KeypointRefinement


def test_building_it_draws_nothing_from_the_global_random_state() -> None:
    torch.manual_seed(3)
    plain = HyKeyNet(channels=(4, 8, 8), dim=8)
    after_plain = torch.rand(4)
    torch.manual_seed(3)
    refined = HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2)
    assert torch.equal(torch.rand(4), after_plain)
    detector = {k: v for k, v in refined.state_dict().items() if not k.startswith("refinement.")}
    assert detector.keys() == plain.state_dict().keys()
    assert all(torch.equal(v, plain.state_dict()[k]) for k, v in detector.items())
    assert refined.init_args["refine_radius"] == 2 and "refine_radius" not in plain.init_args
    with pytest.raises(ValueError, match="refine_radius must be a whole number"):
        HyKeyNet(refine_radius=-1)
    with pytest.raises(ValueError, match="refine_width must be a whole number of channels >= 1, got 'abc'"):
        HyKeyNet(refine_radius=2, refine_width="abc")


def test_off_or_untrained_it_gives_the_detectors_keypoints_bit_for_bit() -> None:
    torch.manual_seed(0)
    net = HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2).eval()
    torch.manual_seed(0)
    paper = HyKeyNet(channels=(4, 8, 8), dim=8).eval()
    x = torch.rand(2, 16, 48, 64)
    with torch.no_grad():
        want = paper.detect(x, 40)
        paper.subpixel = "quadratic"
        want_quadratic = paper.detect(x, 40)
        assert net.keypoint_refinement() == "quadratic-learned"  # "auto" for a network with a refinement
        untrained = net.detect(x, 40)  # its last layer starts at zero: a uniform heat map, offset 0
        net.subpixel = "learned"
        untrained_from_soft_argmax = net.detect(x, 40)
        torch.nn.init.normal_(net.refinement.layers[-1].weight, std=0.5)
        net.subpixel = "auto"
        trained = net.detect(x, 40)
        net.subpixel = "soft-argmax"
        off = net.detect(x, 40)
    for a, q, b, b_soft, c, d in zip(want, want_quadratic, untrained, untrained_from_soft_argmax, trained, off):
        assert torch.equal(a.keypoints, d.keypoints) and torch.equal(a.descriptors, d.descriptors)
        assert torch.allclose(q.keypoints, b.keypoints, atol=1e-5)
        assert torch.allclose(a.keypoints, b_soft.keypoints, atol=1e-5)
        moved = (c.keypoints - q.keypoints).abs()
        assert 0 < moved.max() <= 2.0 + 1e-5  # within its radius
    paper.subpixel = "learned"
    with pytest.raises(ValueError, match="has no learned refinement"):
        paper.detect(x, 40)


def test_the_plain_and_cpu_kernel_paths_refine_alike() -> None:
    torch.manual_seed(1)
    net = HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2).eval()
    torch.nn.init.normal_(net.refinement.layers[-1].weight, std=0.5)
    x = torch.rand(1, 16, 40, 56)
    with torch.no_grad():
        net.implementation = "plain"
        plain = net.detect(x, 30)[0].keypoints
        net.implementation = "cpu"
        kernels = net.detect(x, 30)[0].keypoints
    assert torch.allclose(plain, kernels, atol=1e-4)


def _train_ongaussian_blobs(refinement: KeypointRefinement, steps: int, seed: int = 0) -> None:
    """Blobs of random sub-pixel centres, keypoints up to 1 px off them: learn to put each on its centre."""
    rng = np.random.default_rng(seed)
    optimiser = torch.optim.Adam(refinement.parameters(), lr=3e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, steps)
    grid = np.stack(np.meshgrid(np.arange(8, 120, 14), np.arange(8, 88, 14)), -1).reshape(-1, 2).astype(float)
    for _ in range(steps):
        centres = grid + rng.uniform(-0.5, 0.5, grid.shape)
        image = gaussian_blobs(96, 128, centres, rng.uniform(0.8, 1.6))
        start = torch.from_numpy(centres + rng.uniform(-1, 1, centres.shape)).float()[None]
        refined = start + refinement(torch.cat([image, image], 1), start)
        loss = (refined - torch.from_numpy(centres).float()[None]).norm(dim=-1).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()


def test_it_learns_to_place_a_keypoint_within_0_05_px_and_follows_a_sub_pixel_shift() -> None:
    torch.manual_seed(0)
    refinement = KeypointRefinement(2, radius=2, width=16, seed=0)
    _train_ongaussian_blobs(refinement, 800)
    rng = np.random.default_rng(99)
    grid = np.stack(np.meshgrid(np.arange(10, 110, 14), np.arange(10, 80, 14)), -1).reshape(-1, 2).astype(float)
    centres = grid + rng.uniform(-0.5, 0.5, grid.shape)
    start = torch.from_numpy(centres + rng.uniform(-0.8, 0.8, centres.shape)).float()[None]
    shift = np.array([0.37, -0.21])
    with torch.no_grad():
        placed = []
        for offset in (np.zeros(2), shift):
            image = gaussian_blobs(96, 128, centres + offset, 1.2)
            points = start + torch.from_numpy(offset).float()
            placed.append((points + refinement(torch.cat([image, image], 1), points))[0].double().numpy())
    error = np.linalg.norm(placed[0] - centres, axis=1)
    assert error.max() < 0.05, error.max()
    moved = placed[1] - placed[0]
    assert np.abs(moved - shift).max() < 0.05, np.abs(moved - shift).max()


def _keypoints(points: torch.Tensor) -> KeypointSet:
    b, k = points.shape[:2]
    ones = torch.ones(b, k, dtype=torch.bool)
    return KeypointSet(points, torch.ones(b, k), torch.zeros(b, k, 4), torch.zeros(b, k), ones, ones)


def test_the_planar_loss_against_a_hand_computation() -> None:
    """Three detections and their partners under a known homography, refined by known offsets: the loss is the
    mean of the two views' mean distances (numpy float64), and a partner 4 px off (another peak) is left out."""
    h01 = torch.tensor([[[1.02, 0.01, 3.0], [-0.02, 0.98, -2.0], [1e-4, 0.0, 1.0]]], dtype=torch.float64)
    p0 = torch.tensor([[[20.0, 30.0], [60.0, 15.0], [40.0, 50.0]]], dtype=torch.float64)
    p1 = warp_points(p0, h01) + torch.tensor([[[0.3, -0.2], [-0.5, 0.1], [4.0, 0.0]]], dtype=torch.float64)
    ctx = LossContext(_keypoints(p0), _keypoints(p1), torch.zeros(1, 1, 80, 100), torch.zeros(1, 1, 80, 100), h01)
    d0 = torch.tensor([[[0.1, 0.1], [-0.2, 0.0], [0.0, 0.0]]], dtype=torch.float64)
    d1 = torch.tensor([[[0.0, 0.2], [0.1, -0.1], [0.0, 0.0]]], dtype=torch.float64)
    loss = planar_refinement_loss(ctx, p0 + d0, p1 + d1, max_px=3.0)

    h, hinv = h01[0].numpy(), np.linalg.inv(h01[0].numpy())

    def warp(m: np.ndarray, p: np.ndarray) -> np.ndarray:
        q = m @ np.array([p[0], p[1], 1.0])
        return q[:2] / q[2]

    r0, r1 = (p0 + d0)[0].numpy(), (p1 + d1)[0].numpy()
    e1 = [np.linalg.norm(warp(h, r0[i]) - r1[i]) for i in (0, 1)]
    e0 = [np.linalg.norm(warp(hinv, r1[i]) - r0[i]) for i in (0, 1)]
    assert float(loss) == pytest.approx(0.5 * (np.mean(e0) + np.mean(e1)), abs=1e-6)


def test_its_loss_trains_the_refinement_alone(batch: dict) -> None:
    from hykey_lit.training import HyKeyLitModule

    torch.manual_seed(0)
    module = HyKeyLitModule(network=HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2), top_k=32)
    losses = module.compute_losses(batch, epi_weight=0.25)
    assert set(losses) == {"pk", "rp", "rel", "desc", "epi", "refine"} and torch.isfinite(losses["refine"])
    losses["refine"].backward()
    own = {id(p) for p in module.network.refinement.parameters()}
    assert all(p.grad is None for p in module.network.parameters() if id(p) not in own)
    assert module.network.refinement.layers[-1].weight.grad.abs().sum() > 0


@pytest.fixture(scope="module")
def batch(tiny_data: dict) -> dict:
    from hykey_lit.data import HyKeyDataModule

    dm = HyKeyDataModule(robotic_root=str(tiny_data["robotic"]), invivo_root=str(tiny_data["invivo"]),
                         batch_size=4, frames_per_epoch=4, num_workers=0, partner_stride=2, partner_max_offset=6)
    return next(iter(dm.train_dataloader()))


@pytest.mark.slow
def test_the_detector_trains_bit_for_bit_as_without_it(tiny_data: dict, tmp_path: Path) -> None:
    """The tiny fit (gradient clipping on) with and without the refinement (and its jitter): the same detector
    weights, and the refinement moved from its start."""
    from hykey_lit.fit import main as fit_main

    def fit(name: str, *extra: str) -> dict:
        fit_main(["--config", "tiny", "--runs_dir", str(tmp_path), "--run_name", name, "--wandb.enabled", "false",
                  "--data.robotic_root", str(tiny_data["robotic"]), "--data.invivo_root", str(tiny_data["invivo"]),
                  "--test", "false", "--trainer.max_epochs", "2", *extra])
        return torch.load(tmp_path / name / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]

    plain = fit("plain")
    # the jitter's draws come from a generator of its own: the detector's random points stay as they were
    refined = fit("refined", "--model.network.init_args.refine_radius", "2", "--model.refine_jitter_px", "0.5")
    assert {k for k in refined if not k.startswith("network.refinement.")} == set(plain)
    for key, value in plain.items():
        assert torch.equal(value, refined[key]), key
    assert refined["network.refinement.layers.4.weight"].abs().sum() > 0


@pytest.mark.slow
def test_the_onnx_graph_refines_as_pytorch_does(tmp_path: Path) -> None:
    ort = pytest.importorskip("onnxruntime")
    from hykey_lit.onnx_export import export_onnx

    torch.manual_seed(5)
    net = HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2).eval()
    torch.nn.init.normal_(net.refinement.layers[-1].weight, std=0.5)
    session = ort.InferenceSession(str(export_onnx(net, tmp_path / "net.onnx", top_k=48)),
                                   providers=["CPUExecutionProvider"])
    cube = torch.rand(1, 16, 40, 72) * 0.8 + 0.1
    keypoints, valid = (session.run(None, {"cube": cube.numpy()})[i] for i in (2, 5))
    with torch.no_grad():
        ours = net.detect(cube, 48)[0].keypoints.numpy()
        net.subpixel = "soft-argmax"
        unrefined = net.detect(cube, 48)[0].keypoints.numpy()
    theirs = keypoints[0][valid[0]]
    assert len(theirs) == len(ours) > 0
    np.testing.assert_allclose(theirs, ours, atol=1e-3)  # the same order: both keep DKD's top-k order
    assert np.abs(ours - unrefined).max() > 0.01


def test_a_checkpoint_keeps_it_and_evaluate_resolves_auto(tmp_path: Path) -> None:
    """A fit checkpoint of a refined network rebuilds it (weights and option); ``--subpixel auto`` is its
    refinement, ``soft-argmax`` turns it off (another cache key), and ``learned`` on a network without one is
    refused naming the file; the reference export refuses it."""
    from hykey_lit.checkpoints import CheckpointError, network_spec
    from hykey_lit.config_checks import ConfigError
    from hykey_lit.evaluation import make_detector
    from hykey_lit.export import main as export_main

    def save(net: HyKeyNet, name: str) -> Path:
        path = tmp_path / name
        torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                    "hyper_parameters": {"network_spec": network_spec(net)}}, path)
        return path

    torch.manual_seed(2)
    net = HyKeyNet(channels=(4, 8, 8), dim=8, refine_radius=2)
    torch.nn.init.normal_(net.refinement.layers[-1].weight, std=0.5)
    refined, plain = save(net, "refined.ckpt"), save(HyKeyNet(channels=(4, 8, 8), dim=8), "plain.ckpt")
    auto, off = make_detector(str(refined), 40), make_detector(str(refined), 40, subpixel="soft-argmax")
    assert auto.subpixel == "quadratic-learned" and off.subpixel == "soft-argmax"
    assert auto.identity()["subpixel"] == "quadratic-learned" and "subpixel" not in off.identity()
    cube = torch.rand(16, 40, 56) * 0.8 + 0.1
    with torch.no_grad():
        want = net.eval().detect(cube[None], 40)[0].keypoints.double().numpy()
    np.testing.assert_allclose(auto.detect([cube])[0].keypoints, want, atol=1e-5)
    assert np.abs(off.detect([cube])[0].keypoints - want).max() > 0.01
    assert make_detector(str(plain), 40).subpixel == "soft-argmax"
    for mode in ("learned", "quadratic-learned"):
        with pytest.raises(ConfigError, match=rf"plain.ckpt: --subpixel '{mode}': this HyKeyNet has no learned"):
            make_detector(str(plain), 40, subpixel=mode)
    with pytest.raises(CheckpointError, match="refine_radius: 2"):
        export_main([str(refined), "--to", "reference", str(tmp_path / "out.ckpt")])


def test_the_jitter_moves_each_start_within_its_bound_from_its_own_generator() -> None:
    from hykey_lit.losses.refinement import refined_detections

    points = torch.rand(2, 50, 2) * 30 + 5
    kps = _keypoints(points)
    outputs = {"input": torch.rand(2, 3, 40, 40), "scores": torch.rand(2, 1, 40, 40)}
    state = torch.get_rng_state()
    starts = [refined_detections(lambda maps, p: p, outputs, kps, 0.5, torch.Generator().manual_seed(7))
              for _ in range(2)]
    assert torch.equal(torch.get_rng_state(), state)  # the global state untouched
    assert torch.equal(starts[0], starts[1])  # the same seed, the same draws
    moved = (starts[0] - points).abs()
    assert moved.max() <= 0.5 and moved.max() > 0.4 and moved.mean() > 0.2
    assert torch.equal(refined_detections(lambda maps, p: p, outputs, kps), points)
