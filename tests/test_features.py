"""One detector result type and one matcher: every detector returns ``Features``; ``hykey_lit.match`` is mutual
nearest neighbours, checked against OpenCV's cross-checked brute-force matcher."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch

from hykey_lit import Features, HyKeyNet, match


def _opencv_pairs(d0: np.ndarray, d1: np.ndarray, norm: int) -> set[tuple[int, int]]:
    found = cv2.BFMatcher(norm, crossCheck=True).match(d0, d1)
    return {(m.queryIdx, m.trainIdx) for m in found}


def test_match_is_mutual_nearest_neighbours_as_opencv_finds_them() -> None:
    rng = np.random.default_rng(0)
    d0 = rng.normal(size=(60, 32)).astype(np.float32)
    d1 = np.concatenate([d0[:40] + 0.05 * rng.normal(size=(40, 32)), rng.normal(size=(30, 32))]).astype(np.float32)
    d0 /= np.linalg.norm(d0, axis=1, keepdims=True)
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    ours = match(Features(np.zeros((60, 2)), d0), Features(np.zeros((70, 2)), d1))
    assert ours.dtype == np.int64 and ours.shape[1] == 2
    assert {tuple(p) for p in ours.tolist()} == _opencv_pairs(d0, d1, cv2.NORM_L2)  # unit rows: L2 = cosine
    bits0 = rng.integers(0, 256, size=(50, 32), dtype=np.uint8)
    bits1 = np.concatenate([bits0[:30] ^ (rng.random((30, 32)) < 0.02).astype(np.uint8),
                            rng.integers(0, 256, size=(25, 32), dtype=np.uint8)])
    ours = match(bits0, bits1)  # the descriptor arrays themselves are accepted too
    assert {tuple(p) for p in ours.tolist()} == _opencv_pairs(bits0, bits1, cv2.NORM_HAMMING)
    assert match(d0[:0], d1).shape == (0, 2)


def test_every_detector_returns_features_with_the_image_size(tmp_path) -> None:  # noqa: ANN001
    from hykey_lit import load_detector
    from hykey_lit.checkpoints import network_spec
    from hykey_lit.evaluation.detectors import ClassicalDetector, LearnedDetector

    torch.manual_seed(0)
    net = HyKeyNet(channels=(4, 8, 8), dim=8).eval()
    path = tmp_path / "net.ckpt"
    torch.save({"state_dict": {f"network.{k}": v for k, v in net.state_dict().items()},
                "hyper_parameters": {"network_spec": network_spec(net)}}, path)
    cube = torch.rand(16, 40, 56)
    from_network = net.detect(cube[None], top_k=30)[0]
    from_detector = load_detector(path).detect(cube, top_k=30)
    batch = load_detector(path).detect([cube, cube], top_k=30)
    learned = LearnedDetector(str(path), 30).detect([cube])[0]
    for found in (from_network, from_detector, *batch, learned, *ClassicalDetector("sift", 50).detect([cube]),
                  *ClassicalDetector("orb", 50).detect([cube])):
        assert isinstance(found, Features) and found.image_size == (40, 56)
        assert found["keypoints"].shape == (len(found), 2) and found.descriptors.shape[0] == len(found)
    assert isinstance(from_network.keypoints, torch.Tensor) and from_network.dispersity is not None
    assert np.array_equal(from_detector.keypoints, from_network.keypoints.detach().numpy())
    assert np.array_equal(learned.keypoints, from_detector.keypoints.astype(np.float64))
    assert set(from_detector.keys()) == {"keypoints", "descriptors", "scores"}
    with pytest.raises(KeyError):
        from_detector["dispersity"]  # not set for a Detector's result: a mapping would not have it either
