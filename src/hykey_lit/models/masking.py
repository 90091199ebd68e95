"""The input-intensity validity mask (docs/protocol.md, Normalisation and the validity mask)."""

from __future__ import annotations

from torch import Tensor

# A pixel is valid iff the mean over bands of the network input lies in [0.01, 0.95]: this removes the dark
# outside of the laparoscope's circular field stop and saturated specular highlights.
MASK_MIN_MEAN = 0.01
MASK_MAX_MEAN = 0.95


# the camera's bands (data.bands.N_BANDS; a test keeps the two equal): models do not import the data package
CUBE_BANDS = 16

def intensity_mask(x: Tensor, low: float = MASK_MIN_MEAN, high: float = MASK_MAX_MEAN) -> Tensor:
    """Validity mask of a normalised cube.

    Args:
        x: (B, C, H, W) input in [0, 1].
        low, high: inclusive bounds on the per-pixel band mean.

    Returns:
        (B, 1, H, W) bool, True where the pixel is valid.
    """
    if x.dim() != 4:
        raise ValueError(f"intensity_mask expects (B, C, H, W), got shape {tuple(x.shape)}")
    mean = x.mean(dim=1, keepdim=True)
    return (mean >= low) & (mean <= high)
