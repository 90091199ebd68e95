"""The robust estimators by name (``hykey_lit.estimators``): OpenCV's USAC-MAGSAC and PoseLib recover a known
relative pose from exact and from noisy correspondences, fail cleanly on too few, and are chosen and recorded by
name."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hykey_lit.config_checks import ConfigError
from hykey_lit.estimators import POSE_ESTIMATORS, pose_estimator
from hykey_lit.metrics.pose import FAILURE_DEG, pair_pose_error, pose_error

K = np.array([[320.0, 0, 256], [0, 320.0, 136], [0, 0, 1]])


def _scene(n: int, seed: int, noise_px: float = 0.0, outliers: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Points on a bumpy surface 5-8 cm away seen by two cameras 1 cm apart with 8 deg between them."""
    rng = np.random.default_rng(seed)
    x = np.c_[rng.uniform(-0.03, 0.03, n), rng.uniform(-0.02, 0.02, n), rng.uniform(0.05, 0.08, n)]
    angle = np.radians(8.0)
    axis = np.array([0.2, 1.0, 0.1]) / np.linalg.norm([0.2, 1.0, 0.1])
    skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    r = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew  # Rodrigues, in float64
    t = np.array([0.01, 0.002, -0.001])

    def project(points: np.ndarray) -> np.ndarray:
        p = points @ K.T
        return p[:, :2] / p[:, 2:]

    m0, m2 = project(x), project(x @ r.T + t)
    m2 = m2 + rng.normal(0, noise_px, m2.shape)
    bad = rng.random(n) < outliers
    m2[bad] = rng.uniform([0, 0], [512, 272], (int(bad.sum()), 2))
    return m0, m2, r, t


@pytest.mark.parametrize("name", sorted(POSE_ESTIMATORS))
def test_exact_correspondences_give_the_pose_within_a_hundredth_of_a_degree(name: str) -> None:
    m0, m2, r, t = _scene(200, seed=0)
    estimator = pose_estimator(name)
    pose = estimator(m0, m2, K, K)
    assert pose is not None
    assert pose_error(pose[0], pose[1], r, t) < 0.01
    assert abs(np.linalg.norm(pose[1]) - 1) < 1e-9  # a unit direction
    assert pair_pose_error(m0, m2, K, K, r, t, estimator) == pytest.approx(pose_error(pose[0], pose[1], r, t))


# the largest error of five scenes (measured: opencv 0.21-0.39 deg clean, 1.8-4.4 deg with outliers; poselib
# 0.13-0.41 and 0.24-0.41 deg): PoseLib's local optimisation is what the outliers cost OpenCV's MAGSAC
NOISY_BOUNDS = {("opencv", 0.0): 0.6, ("opencv", 0.3): 6.0, ("poselib", 0.0): 0.6, ("poselib", 0.3): 0.6}


@pytest.mark.parametrize("name, outliers", sorted(NOISY_BOUNDS))
def test_noisy_correspondences_stay_within_the_expected_error(name: str, outliers: float) -> None:
    """0.5 px noise (and 30% outliers) at 8 deg, 1 cm baseline, five scenes; the same matches give the same
    answer (both estimators are seeded)."""
    estimator = pose_estimator(name)
    errors = []
    for seed in range(5):
        m0, m2, r, t = _scene(300, seed=seed, noise_px=0.5, outliers=outliers)
        errors.append(pair_pose_error(m0, m2, K, K, r, t, estimator))
        assert pair_pose_error(m0, m2, K, K, r, t, estimator) == errors[-1]
    assert max(errors) < NOISY_BOUNDS[name, outliers], errors
    assert max(errors) > 0.01  # noise moves the pose: the scene is not degenerate


@pytest.mark.parametrize("name", sorted(POSE_ESTIMATORS))
def test_too_few_matches_and_no_baseline_are_failures(name: str) -> None:
    m0, m2, r, t = _scene(4, seed=1)
    estimator = pose_estimator(name)
    assert estimator(m0, m2, K, K) is None
    assert pair_pose_error(m0, m2, K, K, r, t, estimator) == FAILURE_DEG
    m0, m2, r, _ = _scene(50, seed=1)
    assert pair_pose_error(m0, m2, K, K, r, np.zeros(3), estimator) == FAILURE_DEG


def test_an_estimator_is_chosen_by_name_and_says_what_it_is() -> None:
    with pytest.raises(ConfigError, match=r"--estimator 'ransac': not an estimator; choose one of opencv, poselib"):
        pose_estimator("ransac")
    with pytest.raises(ConfigError, match=r"model.pose_estimator threshold -1: must be > 0 px"):
        pose_estimator("opencv", -1.0, key="model.pose_estimator")
    assert pose_estimator("poselib", 2.0).describe() == {"threshold_px": 2.0, "seed": 0, "name": "poselib"}
    assert pose_estimator().describe() == {"threshold_px": 1.0, "confidence": 0.99999, "name": "opencv"}


def test_the_estimator_is_recorded_in_the_summary_and_moves_the_pose_numbers(tiny_data: dict, tmp_path: Path) -> None:
    from hykey_lit.evaluate import main as evaluate_main

    root = str(Path(tiny_data["robotic"]).parent)
    out = {}
    for name in ("opencv", "poselib"):
        result = evaluate_main(["--detector", "sift", "--data", root, "--step", "3", "--out", str(tmp_path / name),
                                "--no-figures", "--estimator", name])
        summary = json.loads((tmp_path / name / "sift" / "summary.json").read_text())
        assert summary["estimator"]["name"] == name and summary["estimator"]["threshold_px"] == 1.0
        out[name] = result["sift"]["overall"]
    planar = [k for k in out["opencv"] if k.startswith("planar/")]
    assert all(out["opencv"][k] == out["poselib"][k] for k in planar)  # the estimator is the pose's only
    assert out["opencv"]["pose/pairs"] == out["poselib"]["pose/pairs"] > 0
