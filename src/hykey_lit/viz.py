"""Figures any part can call: pseudo-RGB, matches, epipolar lines. They return RGB uint8 arrays (for W&B and
PNG files) and never open a window."""

from __future__ import annotations

import numpy as np
import torch

from .data.formats.bands import PSEUDO_RGB_BANDS


def pseudo_rgb(cube: torch.Tensor | np.ndarray) -> np.ndarray:
    """(16, H, W) -> (H, W, 3) uint8 from bands 597/532/459 nm as R/G/B, min-max per image (docs/protocol.md, RGB
    frames)."""
    c = cube.detach().float().cpu().numpy() if isinstance(cube, torch.Tensor) else np.asarray(cube, np.float32)
    rgb = c[list(PSEUDO_RGB_BANDS)].transpose(1, 2, 0)
    lo, hi = float(rgb.min()), float(rgb.max())
    return ((rgb - lo) / max(hi - lo, 1e-8) * 255).astype(np.uint8)


def _figure_to_array(fig) -> np.ndarray:  # noqa: ANN001
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return image


def plot_matches(image0: np.ndarray, image1: np.ndarray, points0: np.ndarray, points1: np.ndarray,
                 colours: np.ndarray | str = "lime", title: str = "", path: str | None = None,
                 keypoints0: np.ndarray | None = None, keypoints1: np.ndarray | None = None,
                 lines1: np.ndarray | None = None) -> np.ndarray:
    """Side-by-side images with a line per match.

    Args:
        image0, image1: (H, W, 3) uint8.
        points0, points1: (N, 2) matched pixels.
        colours: one colour, or (N, 3) RGB in [0, 1] per match.
        keypoints0, keypoints1: optional (K, 2) detections drawn as small dots.
        lines1: optional (L, 3) epipolar lines a x + b y + c = 0 in image 1.
        path: also save the figure there (PNG).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = image0.shape[:2]
    canvas = np.concatenate([image0, np.zeros((h, max(4, w // 50), 3), np.uint8), image1], axis=1)
    offset = w + max(4, w // 50)
    fig = plt.figure(figsize=(14, 7 * h / max(canvas.shape[1] / 2, 1)), dpi=100)
    ax = fig.add_axes([0, 0, 1, 0.93])
    ax.imshow(canvas)
    for kps, dx in ((keypoints0, 0), (keypoints1, offset)):
        if kps is not None and len(kps):
            ax.scatter(kps[:, 0] + dx, kps[:, 1], s=2, c="yellow", alpha=0.6, linewidths=0)
    if len(points0):
        segments = np.stack([points0, points1 + [offset, 0]], axis=1)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segments, colors=colours, linewidths=0.8, alpha=0.85))
        ax.scatter(points0[:, 0], points0[:, 1], s=4, c=colours if not isinstance(colours, str) else colours)
        ax.scatter(points1[:, 0] + offset, points1[:, 1], s=4, c=colours if not isinstance(colours, str) else colours)
    if lines1 is not None:
        xs = np.array([0, w - 1], dtype=np.float64)
        for a, b, c in lines1:
            if abs(b) > 1e-9:
                ax.plot(xs + offset, -(a * xs + c) / b, color="cyan", linewidth=0.7)
    ax.set_xlim(0, canvas.shape[1])
    ax.set_ylim(h, 0)
    ax.axis("off")
    fig.suptitle(title, fontsize=11)
    if path is not None:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    return _figure_to_array(fig)


def correctness_colours(errors: np.ndarray, threshold: float) -> np.ndarray:
    """Green for errors within ``threshold``, red beyond (N, 3)."""
    good = np.asarray(errors) <= threshold
    return np.where(good[:, None], [[0.1, 0.9, 0.1]], [[0.95, 0.1, 0.1]])


def error_colours(errors: np.ndarray, max_error: float) -> np.ndarray:
    """Green (0) to red (>= max_error), e.g. for Sampson errors of real pairs (N, 3)."""
    t = np.clip(np.asarray(errors, dtype=np.float64) / max_error, 0, 1)[:, None]
    return (1 - t) * np.array([[0.1, 0.9, 0.1]]) + t * np.array([[0.95, 0.1, 0.1]])


def match_figure(image0: np.ndarray, image1: np.ndarray, keypoints0: np.ndarray, keypoints1: np.ndarray,
                 matches: np.ndarray, *, homography: np.ndarray | None = None,
                 pose: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None, threshold: float = 3.0,
                 name: str = "", detail: str = "", path: str | None = None, show_keypoints: bool = False
                 ) -> tuple[np.ndarray, str, dict[str, float]]:
    """The one match figure of training, ``evaluate`` and ``infer``: the matches (M, 2) of two views, green
    within ``threshold`` px of the truth and red beyond. With ``homography`` (H_01: a planar pair) the error is
    the distance to the warped point and the title gives MMA; with ``pose`` (K0, K1, R_01, t_01: a real pair) it
    is the Sampson distance (coloured up to 2 x ``threshold``), five epipolar lines are drawn, and the title gives
    the median. Returns the image, its title and its numbers (``mma`` or ``median_sampson_px``)."""
    import torch

    from .geometry import fundamental_from_pose, sampson_distance, warp_points

    kp0, kp1 = np.asarray(keypoints0, np.float64), np.asarray(keypoints1, np.float64)
    m = np.asarray(matches, dtype=np.int64).reshape(-1, 2)
    a, b = kp0[m[:, 0]], kp1[m[:, 1]]
    counts = f"{len(kp0)}/{len(kp1)} keypoints, {len(m)} matches"
    lines = None
    if homography is not None:
        warped = warp_points(torch.from_numpy(a)[None], torch.as_tensor(homography, dtype=torch.float64)[None])[0]
        errors = np.linalg.norm(warped.numpy() - b, axis=1) if len(m) else np.zeros(0)
        numbers = {"mma": float((errors <= threshold).mean()) if len(m) else 0.0}
        colours = correctness_colours(errors, threshold)
        summary = f"MMA@{threshold:g}px {100 * numbers['mma']:.1f}%"
    elif pose is not None:
        f = fundamental_from_pose(*(torch.as_tensor(v, dtype=torch.float64) for v in pose))
        errors = sampson_distance(torch.from_numpy(a)[None], torch.from_numpy(b)[None], f[None])[0].numpy() \
            if len(m) else np.zeros(0)
        numbers = {"median_sampson_px": float(np.median(errors)) if len(m) else float("nan")}
        colours = error_colours(errors, 2 * threshold)
        summary = f"median Sampson {numbers['median_sampson_px']:.2f} px"
        lines = (np.concatenate([a[:5], np.ones((min(5, len(a)), 1))], 1) @ f.numpy().T) if len(a) else None
    else:
        raise ValueError("match_figure needs the pair's homography or its pose")
    title = f"{name + ': ' if name else ''}{counts}, {summary}{' ' + detail if detail else ''}"
    image = plot_matches(image0, image1, a, b, colours, title=title, path=path,
                         keypoints0=kp0 if show_keypoints else None, keypoints1=kp1 if show_keypoints else None,
                         lines1=lines)
    return image, title, numbers
