"""What the network sees of the 16-band cube (``model.input``): the paper's question, do the bands help?

- ``hsi``: the 16 normalised bands (the paper's HyKey);
- ``rgb``: a pseudo-RGB image: the bands' counts to CIE 1931 XYZ by the least-squares map of
  ``spectra.bands_to_xyz_matrix`` (fitted on tissue spectra), each image exposed so that its 99th
  percentile of Y is 0.9 (as the generator exposes its pseudo-RGB frames), then the sRGB curve: 3 channels;
- ``mean``: the mean of the normalised bands, 1 channel (a grey camera);
- ``bands=0,2,4,...``: those bands (e.g. the 8 alternate ones);
- ``camera``: the RGB camera's frame registered to the cube (docs/protocol.md, RGB frames), 3 channels: the
  data then deliver 19 channels, the 16 bands and the frame's RGB (``data.with_rgb``, set by ``fit``), and
  the view keeps the last three (the learned RGB baselines of the paper's Tables 2 and 3).

The validity mask is always the 16-band cube's (``DenseKeypointNet.pad_and_mask``), so every input is trained
and scored on the same pixels.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor, nn

from ..data.formats.bands import DARK_COUNTS, N_BANDS

KINDS = ("hsi", "rgb", "mean", "camera", "bands=...")
CAMERA_CHANNELS = 3  # appended after the 16 bands when the input is the registered RGB camera frame


def parse_input(text: str) -> tuple[str, tuple[int, ...]]:
    """``"rgb"`` -> ("rgb", ()); ``"bands=0,2,4"`` -> ("bands", (0, 2, 4))."""
    text = str(text).strip()
    if text in ("hsi", "rgb", "mean", "camera"):
        return text, ()
    if text.startswith("bands="):
        try:
            picks = tuple(int(v) for v in text[len("bands="):].strip("[]() ").split(",") if v.strip())
        except ValueError as exc:
            raise ValueError(f"model.input {text!r}: bands=... takes band indices 0-15, e.g. bands=0,2,4") from exc
        if not picks or len(set(picks)) != len(picks) or min(picks) < 0 or max(picks) >= N_BANDS:
            raise ValueError(f"model.input {text!r}: distinct band indices in 0-{N_BANDS - 1} expected")
        return "bands", tuple(sorted(picks))
    raise ValueError(f"model.input {text!r}: choose one of {KINDS}")


def input_channels(text: str) -> int:
    kind, picks = parse_input(text)
    return {"hsi": N_BANDS, "rgb": 3, "mean": 1, "camera": CAMERA_CHANNELS}.get(kind, len(picks))


def needs_camera_frames(text: str) -> bool:
    """Whether ``model.input`` reads the RGB camera's frames (the data must stack them after the bands)."""
    return parse_input(text)[0] == "camera"


class SpectralInput(nn.Module):
    """(B, 16, H, W) normalised cube (19 channels for ``camera``) -> (B, C, H, W) network input,
    C = ``input_channels(kind)``."""

    def __init__(self, kind: str, band_lo: np.ndarray | None = None, band_hi: np.ndarray | None = None) -> None:
        super().__init__()
        self.kind_text = kind
        self.kind, self.picks = parse_input(kind)
        if self.kind == "rgb":
            from ..data.formats.normalisation import load_band_stats
            from ..spectra import bands_to_xyz_matrix

            if band_lo is None or band_hi is None:
                stats = load_band_stats(None)
                band_lo, band_hi = stats.lo, stats.hi
            # buffers: the band stats the counts are recovered with travel with the weights
            self.register_buffer("band_lo", torch.zeros(N_BANDS))
            self.register_buffer("band_hi", torch.ones(N_BANDS))
            self.register_buffer("dark", torch.zeros(()))
            self.register_buffer("to_xyz", torch.as_tensor(bands_to_xyz_matrix(), dtype=torch.float32))
            self.set_band_stats(band_lo, band_hi)

    @property
    def channels(self) -> int:
        return input_channels(self.kind_text)

    @property
    def input_bands(self) -> int:
        """Channels the view takes: the 16 bands, and the camera's RGB after them for ``camera``."""
        return N_BANDS + (CAMERA_CHANNELS if self.kind == "camera" else 0)

    def set_band_stats(self, lo: np.ndarray, hi: np.ndarray) -> None:
        """The normalisation the data use (rgb recovers counts with it)."""
        if self.kind == "rgb":
            self.band_lo.copy_(torch.as_tensor(np.asarray(lo), dtype=torch.float32))
            self.band_hi.copy_(torch.as_tensor(np.asarray(hi), dtype=torch.float32))
            # raw-count stats: the dark level is subtracted; reflectance stats (radiometric data): nothing is
            self.dark.fill_(DARK_COUNTS if float(np.max(hi)) > 1.5 else 0.0)

    def forward(self, x: Tensor) -> Tensor:
        if self.kind == "hsi":
            return x
        if self.kind == "mean":
            return x.mean(dim=1, keepdim=True)
        if self.kind == "bands":
            return x[:, list(self.picks)]
        if self.kind == "camera":
            return x[:, N_BANDS:N_BANDS + CAMERA_CHANNELS]
        lo, hi = self.band_lo.view(1, -1, 1, 1), self.band_hi.view(1, -1, 1, 1)
        signal = (lo + x.float() * (hi - lo) - self.dark).clamp_min(0)
        xyz = torch.einsum("bchw,cd->bdhw", signal, self.to_xyz)
        y99 = torch.quantile(xyz[:, 1].flatten(1), 0.99, dim=1).clamp_min(1e-6).view(-1, 1, 1, 1)
        xyz = xyz * (0.9 / y99)
        srgb_from_xyz = xyz.new_tensor([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415],
                                        [0.0557, -0.2040, 1.0570]])
        linear = torch.einsum("bdhw,rd->brhw", xyz, srgb_from_xyz).clamp(0, 1)
        rgb = torch.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear.clamp_min(1e-12).pow(1 / 2.4) - 0.055)
        return rgb.to(x.dtype)
