"""What every dense detector-descriptor network shares: input checks, output finishing (sigmoid scores,
unit descriptors, the validity mask), and DKD detection. HyKeyNet and the 2D baselines derive from it."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from ..features import Features
from .dkd import DetectedKeypoints, detect_keypoints, sample_descriptors
from .masking import CUBE_BANDS, intensity_mask

# ``subpixel``: "auto" (the network's own), DKD's soft-argmax (the paper's), the log score's parabola at each peak
# (``dkd.quadratic_offsets``), the network's learned refinement (``models/refinement.py``) from the soft-argmax
# (where it is trained from) or from the parabola's vertex ("quadratic-learned": what "auto" picks for a network
# with a refinement, measured best, docs/decisions.md)
KEYPOINT_REFINEMENTS = ("auto", "soft-argmax", "quadratic", "learned", "quadratic-learned")
LEARNED = ("learned", "quadratic-learned")


class DenseKeypointNet(nn.Module):
    """Subclasses set ``bands``, ``dim``, ``radius``, ``temperature``, ``top_k``, ``mask_min``, ``mask_max``,
    ``init_args`` and implement ``dense(x) -> (score logits (B, 1, H, W), raw descriptors (B, D, H, W))``."""

    bands: int
    dim: int
    radius: int
    temperature: float
    top_k: int
    mask_min: float
    mask_max: float
    pad_multiple = 1
    # the detection's sub-pixel refinement (``KEYPOINT_REFINEMENTS``): a test-time choice (``evaluate --subpixel``),
    # not a weight or a constructor argument, so every checkpoint loads under each; "auto": the network's learned
    # refinement from the quadratic vertex where it has one, else DKD's soft-argmax
    subpixel = "auto"

    @property
    def refinement(self) -> nn.Module | None:
        """The learned keypoint refinement (``models/refinement.py``), or None."""
        return self._modules.get("refinement")

    def keypoint_refinement(self) -> str:
        """How ``extract`` places its keypoints: ``subpixel`` with "auto" resolved."""
        mode = self.subpixel
        if mode not in KEYPOINT_REFINEMENTS:
            raise ValueError(f"subpixel must be one of {KEYPOINT_REFINEMENTS}, got {mode!r}")
        if mode == "auto":
            return "quadratic-learned" if self.refinement is not None else "soft-argmax"
        if mode in LEARNED and self.refinement is None:
            raise ValueError(f"subpixel {mode!r}: this {type(self).__name__} has no learned refinement "
                             "(refine_radius 0); use soft-argmax or quadratic")
        return mode

    def refine(self, outputs: dict[str, Tensor], keypoints: Tensor) -> Tensor:
        """(B, K, 2) keypoints moved by the learned refinement, which reads the input view and the scores."""
        assert self.refinement is not None
        maps = torch.cat([outputs["input"].to(outputs["scores"].dtype), outputs["scores"]], dim=1)
        return keypoints + self.refinement(maps, keypoints)

    def set_input_view(self, view: nn.Module) -> None:
        """``model.input`` other than hsi: ``view`` maps the 16-band cube to the network's ``bands`` input
        channels (a submodule, ``input_view``: its buffers are saved with the weights)."""
        self.input_view = view

    @property
    def view(self) -> nn.Module | None:
        return self._modules.get("input_view")

    def _check_input(self, x: Tensor) -> None:
        name = type(self).__name__
        if not isinstance(x, Tensor) or x.dim() != 4:
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise ValueError(f"{name} expects a (B, C, H, W) cube, got {shape}")
        expected = self.view.input_bands if self.view is not None else self.bands
        if x.shape[1] != expected:
            raise ValueError(f"{name} was built for {expected} bands but the input has {x.shape[1]} "
                             f"(shape {tuple(x.shape)}); cubes are (B, bands, H, W)")
        if x.shape[0] < 1 or x.shape[2] < 1 or x.shape[3] < 1:
            raise ValueError(f"{name} got an empty input of shape {tuple(x.shape)}")

    def dense(self, x: Tensor) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def pad_and_mask(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """The input zero-padded at the bottom/right to a multiple of ``pad_multiple``, and the (B, 1, H, W)
        validity mask of the unpadded input (docs/protocol.md, Normalisation and the validity mask; Network)."""
        h, w = x.shape[-2:]
        # of the cube's bands, whatever the network sees (a camera frame stacked after them included)
        valid = intensity_mask(x[:, :CUBE_BANDS], self.mask_min, self.mask_max)
        if self.view is not None:
            x = self.view(x)
        pad_h, pad_w = -h % self.pad_multiple, -w % self.pad_multiple
        return (F.pad(x, (0, pad_w, 0, pad_h)) if pad_h or pad_w else x), valid

    @staticmethod
    def finish(logits: Tensor, raw: Tensor, valid: Tensor) -> dict[str, Tensor]:
        """Crop to the mask's size; sigmoid scores, unit descriptors, both zero where ``valid`` is False."""
        h, w = valid.shape[-2:]
        validf = valid.to(logits.dtype)
        scores = logits[..., :h, :w].sigmoid() * validf
        descriptors = F.normalize(raw[..., :h, :w], dim=1, eps=1e-12) * validf
        return {"scores": scores, "descriptors": descriptors, "valid": valid}

    def forward(self, x: Tensor, sparse_descriptors: bool = False) -> dict[str, Tensor]:
        """``scores`` (B, 1, H, W) in [0, 1], ``descriptors`` (B, D, H, W) unit norm, both zero where
        ``valid`` (B, 1, H, W) is False (docs/protocol.md, Normalisation and the validity mask).
        ``sparse_descriptors`` is accepted for HyKeyNet's
        interface; these networks always return the dense map."""
        self._check_input(x)
        padded, valid = self.pad_and_mask(x)
        return self.finish(*self.dense(padded), valid)

    def detect(self, x: Tensor, top_k: int | None = None) -> list[Features]:
        """One ``Features`` per image, of tensors: ``keypoints`` (N, 2) pixels (x, y), ``scores`` (N,),
        ``descriptors`` (N, D), ``dispersity`` (N,); N <= top_k (points that are not a positive NMS peak are
        dropped)."""
        return self.extract(self(x), top_k)

    def placed_keypoints(self, outputs: dict[str, Tensor], top_k: int) -> DetectedKeypoints:
        """DKD's top-k on the scores, placed as ``subpixel`` says (the one place of that choice: ``extract`` and the
        ONNX graph call it); a learned refinement reads ``outputs["input"]``."""
        mode = self.keypoint_refinement()
        found = detect_keypoints(outputs["scores"], top_k, self.radius, self.temperature,
                                 subpixel="quadratic" if mode.startswith("quadratic") else "soft-argmax")
        if mode in LEARNED:  # the scores stay the peaks' (what ranked them)
            found.keypoints = self.refine(outputs, found.keypoints)
        return found

    def extract(self, outputs: dict[str, Tensor], top_k: int | None = None) -> list[Features]:
        """``detect`` on already computed dense outputs."""
        found = self.placed_keypoints(outputs, top_k or self.top_k)
        descriptors = sample_descriptors(outputs["descriptors"], found.keypoints)
        size = (int(outputs["scores"].shape[-2]), int(outputs["scores"].shape[-1]))
        per_image = []
        for i in range(found.keypoints.shape[0]):
            keep = found.valid[i]
            per_image.append(Features(found.keypoints[i][keep], descriptors[i][keep], found.scores[i][keep], size,
                                      found.dispersity[i][keep]))
        return per_image
