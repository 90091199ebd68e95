"""Partner frame I2 for the epipolar term (docs/protocol.md, Training samples, decided anew here).

The reference scores ~20 random candidates by a rotation/baseline heuristic with a per-worker curriculum,
which makes results depend on worker count and persistence (docs/decisions.md). hykey_lit draws the offset
uniformly from the multiples of ``stride`` up to ``max_offset``, earlier or later, among the frames that
exist: the same stride and range as the reference's mature curriculum, deterministic per
(seed, epoch, index), independent of workers. Evaluation uses the fixed step (``partner_offset``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def partner_candidates(position: int, n_frames: int, stride: int, max_offset: int) -> np.ndarray:
    """Positions at +-k * stride (k >= 1, k * stride <= max_offset) inside [0, n_frames)."""
    if stride < 1:
        raise ValueError(f"partner stride must be >= 1, got {stride}")
    steps = np.arange(stride, max(max_offset, stride) + 1, stride)
    candidates = np.concatenate([position - steps, position + steps])
    return candidates[(candidates >= 0) & (candidates < n_frames)]


def choose_partner(position: int, n_frames: int, stride: int, max_offset: int, rng: np.random.Generator) -> int:
    """A partner position for frame ``position``; the nearest frame when no multiple of the stride exists."""
    candidates = partner_candidates(position, n_frames, stride, max_offset)
    if candidates.size == 0:
        if n_frames < 2:
            raise ValueError("a scene needs at least two frames to draw a partner")
        return position + 1 if position + 1 < n_frames else position - 1
    return int(candidates[rng.integers(candidates.size)])


def fixed_partner(position: int, n_frames: int, offset: int) -> int | None:
    """The evaluation partner ``position + offset`` (None past the end)."""
    partner = position + offset
    return partner if 0 <= partner < n_frames else None


def motion_score(rotation: np.ndarray, translation: np.ndarray) -> float:
    """The release's evaluator's partner score of a relative pose (docs/protocol.md, "Partner frames"):
    [sigmoid(theta) sigmoid(10 (tau - 3e-6)) sigmoid(-6 (tau - 1.5))]^(1/3), theta the rotation angle in
    degrees, tau the baseline in metres: larger for more rotation (and baseline, up to 1.5 m)."""
    cos = np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0)
    theta = float(np.degrees(np.arccos(cos)))
    tau = float(np.linalg.norm(translation))

    def sigmoid(x: float) -> float:
        return float(1 / (1 + np.exp(-x)))

    return (sigmoid(theta) * sigmoid(10 * (tau - 3e-6)) * sigmoid(-6 * (tau - 1.5))) ** (1 / 3)


def larger_motion_partner(position: int, n_frames: int, offset: int,
                          relative_pose: Callable[[int, int], tuple[np.ndarray, np.ndarray]]) -> int | None:
    """The release's evaluation partner: of ``position +- offset``, the one that exists; where both do, the one
    with the larger ``motion_score`` (ties: the later frame). None when neither exists."""
    candidates = [p for p in (position + offset, position - offset) if 0 <= p < n_frames]
    if len(candidates) < 2:
        return candidates[0] if candidates else None
    scores = [motion_score(*relative_pose(position, p)) for p in candidates]
    return candidates[int(np.argmax(scores))]  # argmax keeps the first (later) on ties
