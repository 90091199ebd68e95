"""Sub-pixel localisation of keypoints: known-position peaks and a known sub-pixel shift of a whole map.

DKD's soft-argmax (temperature 0.1 over a 5x5 window) pulls a sharp peak towards its integer pixel; the
quadratic refinement (the log-score parabola's vertex) recovers a Gaussian peak exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from helpers import gaussian_blobs
from hykey_lit.models.dkd import detect_keypoints


@pytest.mark.parametrize("sigma", [0.7, 1.0, 1.5, 2.5])
def test_a_peak_at_a_known_sub_pixel_position_comes_back_within_0_05_px(sigma: float) -> None:
    for dx, dy in ((0.0, 0.0), (0.1, -0.3), (0.25, 0.25), (-0.4, 0.15), (0.49, -0.49)):
        scores = gaussian_blobs(31, 31, np.array([[15 + dx, 15 + dy]]), sigma)
        found = detect_keypoints(scores, 1, radius=2, temperature=0.1, subpixel="quadratic")
        error = float(torch.linalg.norm(found.keypoints[0, 0].double() - torch.tensor([15 + dx, 15 + dy])))
        assert error < 0.05, (sigma, dx, dy, error)


def test_the_soft_argmax_pulls_a_sharp_peak_towards_its_pixel() -> None:
    """The measured cause: at the paper's temperature and radius a peak 0.3 px off its pixel comes back 0.29 px
    off for sigma 0.7 px, 0.18 px for 1 px (and 0.04 px for 1.5 px)."""
    errors = {}
    for sigma in (0.7, 1.0, 1.5):
        scores = gaussian_blobs(31, 31, np.array([[15.3, 15.15]]), sigma)
        found = detect_keypoints(scores, 1, radius=2, temperature=0.1)
        errors[sigma] = float(torch.linalg.norm(found.keypoints[0, 0].double() - torch.tensor([15.3, 15.15])))
    assert errors[0.7] > 0.2 and errors[1.0] > 0.1 and errors[1.5] < 0.06, errors


def test_a_known_sub_pixel_shift_of_a_whole_map_moves_every_refined_keypoint_by_it() -> None:
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(8, 120, 12), np.arange(8, 88, 12)), -1).reshape(-1, 2).astype(float)
    centres = grid + rng.uniform(-0.5, 0.5, grid.shape)  # well apart: 12 px for peaks of sigma 1.2
    shift = np.array([0.37, -0.21])
    for sigma in (0.8, 1.2):
        a = detect_keypoints(gaussian_blobs(96, 128, centres, sigma), len(centres), subpixel="quadratic")
        b = detect_keypoints(gaussian_blobs(96, 128, centres + shift, sigma), len(centres), subpixel="quadratic")
        ka, kb = a.keypoints[0][a.valid[0]].double().numpy(), b.keypoints[0][b.valid[0]].double().numpy()
        assert len(ka) == len(kb) == len(centres)
        nearest = np.linalg.norm(ka[:, None] + shift - kb[None], axis=-1).argmin(1)
        moved = kb[nearest] - ka
        assert np.abs(moved - shift).max() < 0.05, (sigma, np.abs(moved - shift).max())


def test_the_refinement_toggled_off_is_the_soft_argmax_bit_for_bit() -> None:
    from hykey_lit.models import HyKeyNet

    torch.manual_seed(0)
    net = HyKeyNet(channels=(4, 8, 8), dim=8).eval()
    x = torch.rand(2, 16, 48, 64)
    with torch.no_grad():
        outputs = net(x)
        default = net.detect(x, 40)
        plain = detect_keypoints(outputs["scores"], 40, net.radius, net.temperature)  # the call before the option
        net.subpixel = "quadratic"
        refined = net.detect(x, 40)
    assert torch.equal(default[0].keypoints, plain.keypoints[0][plain.valid[0]])
    assert torch.equal(default[1].keypoints, plain.keypoints[1][plain.valid[1]])
    moved = (refined[0].keypoints - default[0].keypoints).abs()
    assert 0 < moved.max() <= 2.5  # the same peaks (within the soft-argmax's radius), placed otherwise
    with pytest.raises(ValueError, match="subpixel must be one of"):
        detect_keypoints(outputs["scores"], 40, subpixel="cubic")
