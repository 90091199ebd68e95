"""The RGB camera of the release (docs/protocol.md, "RGB frames"): raw 8-bit Bayer frames ``RGB/########.npy``,
demosaiced as the release's loader does and registered to the cube's pixel grid by ``H_rgb2hsi``.

OpenCV does the demosaicing and the warp; what is written here is the release's convention around them:
the frame is flipped horizontally, demosaiced as OpenCV's ``BayerRG``, and flipped back. In the frame as
stored, the 2x2 cell is therefore G B / R G (``BAYER_LAYOUT``) for even widths, which ``bayer_mosaic``
writes and a test checks against the decoding.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from .errors import SceneError

BAYER_LAYOUT = "GBRG"  # row 0: G B, row 1: R G, in the stored frame
RGB_FOLDER = "RGB"
REGISTRATION = Path("homographies") / "H_rgb2hsi.npy"
REGISTRATION_INVERSE = Path("homographies") / "H_hsi2rgb.npy"


def debayer(raw: np.ndarray) -> np.ndarray:
    """(H, W) uint8 Bayer frame -> (H, W, 3) float32 RGB in [0, 1], as the release's loader."""
    rgb = cv2.flip(cv2.cvtColor(cv2.flip(raw, 1), cv2.COLOR_BayerRG2RGB), 1)
    return rgb.astype(np.float32) / 255


def bayer_mosaic(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> the (H, W) uint8 Bayer frame whose ``debayer`` is that image (for even W)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[1] % 2:
        raise ValueError(f"expected an (H, W, 3) image of even width, got {rgb.shape}")
    mosaic = np.empty(rgb.shape[:2], np.uint8)
    for k, channel in enumerate(BAYER_LAYOUT):
        r, c = divmod(k, 2)
        mosaic[r::2, c::2] = rgb[r::2, c::2, "RGB".index(channel)]
    return mosaic


def register(rgb: np.ndarray, rgb_to_hsi: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """An (h, w, 3) RGB image warped onto the cube's (H, W) grid: bilinear, zero outside (the release's)."""
    h, w = size
    return cv2.warpPerspective(rgb, rgb_to_hsi, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=0)


def as_bayer(path: Path, frame: np.ndarray) -> np.ndarray:
    """One ``RGB/########.npy`` frame as read: a 2-D 8-bit array (SceneError naming the file otherwise)."""
    if frame.ndim != 2:
        raise SceneError(path, f"an RGB frame must be a 2-D raw Bayer array, got shape {frame.shape}")
    if frame.dtype != np.uint8:
        if frame.dtype.kind not in "ui" or frame.size and (frame.min() < 0 or frame.max() > 255):
            raise SceneError(path, f"an RGB frame holds 8-bit counts (uint8), got {frame.dtype}")
        frame = frame.astype(np.uint8)
    return frame
