"""Training samples: I0, I1 = homography warp of I0, and for robotic scenes I2 = a real second view with its
relative pose. The sample dict is the contract of DESIGN.md."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from ..formats.bands import N_BANDS
from ..formats.errors import SceneError
from ..formats.scene import Scene
from .homography import WarpPreset, sample_homography, warp_images
from .partner import choose_partner, fixed_partner, larger_motion_partner
from .photometric import photometric_augment
from .randomness import STREAM_HOMOGRAPHY, STREAM_PARTNER, STREAM_PHOTOMETRIC, rng_for

SampleKey = int | tuple[int, int]  # index, or (index, epoch) as the samplers yield it


class PairDataset(Dataset):
    """Frames of several scenes as training pairs.

    Args:
        scenes: opened scenes (``open_scene``).
        source: name of the data source, stored in each sample (``"robotic"``, ``"invivo"``).
        with_partner: add I2 with its relative pose (needs poses and intrinsics).
        warp: homography preset (``"paper"``, ``"harder"``) or ``None`` for the identity.
        augment_strength: photometric strength s (0 = off: validation and test).
        augment_partner: apply photometric augmentation to I2 too.
        partner_stride, partner_max_offset: partner draw in training (``partner.choose_partner``).
        partner_offset: a fixed partner offset instead (evaluation: 25; it flips sign at the scene's end).
        seed: base seed; warps and augmentations depend on (seed, epoch, index).
        with_rgb: add the registered RGB frames ``rgb0``/``rgb1``/``rgb2`` (3, H, W) where the scene has them
            (evaluation of RGB baselines; ``rgb1`` is ``rgb0`` under the same homography).
        partner_rule: with ``partner_offset``, ``"forward"`` (``+offset``, ``-offset`` at the scene's end) or
            ``"larger_motion"`` (the release's evaluator: of +-offset the side with the larger motion).
        stack_rgb: every view is the cube's 16 bands followed by the RGB camera's registered frame (19
            channels; ``model.input: camera``), warped together; the photometric draws apply to each part.
    """

    def __init__(
        self,
        scenes: Sequence[Scene],
        source: str,
        with_partner: bool,
        warp: str | WarpPreset | None = "paper",
        augment_strength: float = 0.25,
        augment_partner: bool = True,
        partner_stride: int = 20,
        partner_max_offset: int = 100,
        partner_offset: int | None = None,
        seed: int = 42,
        with_rgb: bool = False,
        partner_rule: str = "forward",
        stack_rgb: bool = False,
    ) -> None:
        if partner_rule not in ("forward", "larger_motion"):
            raise ValueError(f"partner_rule must be forward or larger_motion, got {partner_rule!r}")
        self.partner_rule = partner_rule
        self.scenes = list(scenes)
        self.with_rgb = with_rgb
        self.source = source
        self.with_partner = with_partner
        self.warp = warp
        self.augment_strength = augment_strength
        self.augment_partner = augment_partner
        self.partner_stride, self.partner_max_offset = partner_stride, partner_max_offset
        self.partner_offset = partner_offset
        self.seed = seed
        if with_partner:
            for scene in self.scenes:
                if not scene.has_poses or scene.K is None:
                    raise SceneError(scene.path, "pairs with a second view need poses and intrinsics")
                if len(scene) < 2:
                    raise SceneError(scene.path, "pairs with a second view need at least two frames")
        self.stack_rgb = stack_rgb
        if stack_rgb:
            for scene in self.scenes:
                if not scene.has_rgb:
                    raise SceneError(scene.path / "RGB", "model.input camera needs the RGB camera's frames: "
                                                         f"{scene.rgb_note or 'the scene has no RGB/ folder'}")
        self.index = [(s, f) for s, scene in enumerate(self.scenes) for f in range(len(scene))]

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, key: SampleKey) -> dict[str, Any]:
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        scene_index, position = self.index[index]
        scene = self.scenes[scene_index]
        image0 = self._view(scene, position)
        _, h, w = image0.shape
        if self.warp is None:
            homography = np.eye(3)
        else:
            homography = sample_homography(h, w, rng_for(self.seed, epoch, index, STREAM_HOMOGRAPHY), self.warp)
        h01 = torch.from_numpy(homography).to(torch.float32)
        # the network computes each view's validity mask itself (docs/protocol.md, Normalisation and the validity mask):
        # none is made here
        warped, _ = warp_images(image0.unsqueeze(0), h01.unsqueeze(0), inside=False)
        photometric = rng_for(self.seed, epoch, index, STREAM_PHOTOMETRIC)
        image0 = self._augment(image0, photometric)
        image1 = self._augment(warped[0], photometric)
        sample: dict[str, Any] = {
            "image0": image0,
            "image1": image1,
            "H_01": h01,
            "source": self.source,
            "scene": scene.name,
            "frame0": scene.frame_ids[position],
        }
        if self.with_partner:
            partner = self._partner(scene, position, rng_for(self.seed, epoch, index, STREAM_PARTNER))
            image2 = self._view(scene, partner)
            if self.augment_partner:
                image2 = self._augment(image2, photometric)
            rotation, translation = scene.relative_pose(position, partner)
            k = torch.from_numpy(scene.K).to(torch.float32)
            sample.update({
                "image2": image2,
                "K0": k,
                "K2": k.clone(),
                "R_02": torch.from_numpy(rotation).to(torch.float32),
                "t_02": torch.from_numpy(translation).to(torch.float32),
                "frame2": scene.frame_ids[partner],
            })
            if self.with_rgb and scene.has_rgb:
                sample["rgb2"] = scene.rgb(partner)
        if self.with_rgb and scene.has_rgb:
            sample["rgb0"] = scene.rgb(position)
            sample["rgb1"] = warp_images(sample["rgb0"].unsqueeze(0), h01.unsqueeze(0), inside=False)[0][0]
        return sample

    def _view(self, scene: Scene, position: int) -> torch.Tensor:
        cube = scene.cube(position)
        return torch.cat([cube, scene.rgb(position)]) if self.stack_rgb else cube

    def _augment(self, image: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
        """The photometric draws of one view: the bands and a stacked camera frame each get their own."""
        if image.shape[0] == N_BANDS:
            return photometric_augment(image, self.augment_strength, rng)
        return torch.cat([photometric_augment(image[:N_BANDS], self.augment_strength, rng),
                          photometric_augment(image[N_BANDS:], self.augment_strength, rng)])

    def _partner(self, scene: Scene, position: int, rng: np.random.Generator) -> int:
        n_frames = len(scene)
        if self.partner_offset is not None:
            if self.partner_rule == "larger_motion":
                partner = larger_motion_partner(position, n_frames, self.partner_offset, scene.relative_pose)
            else:
                partner = fixed_partner(position, n_frames, self.partner_offset)
                if partner is None:
                    partner = fixed_partner(position, n_frames, -self.partner_offset)
            if partner is not None:
                return partner
        return choose_partner(position, n_frames, self.partner_stride, self.partner_max_offset, rng)


class RoboticDataset(PairDataset):
    """Robotic ex-vivo scenes: I0, I1 and the real second view I2 with pose."""

    def __init__(self, scenes: Sequence[Scene], **kwargs: Any) -> None:
        kwargs.setdefault("source", "robotic")
        kwargs.setdefault("with_partner", True)
        super().__init__(scenes, **kwargs)


class InVivoDataset(PairDataset):
    """In-vivo scenes (no poses): I0 and I1 only."""

    def __init__(self, scenes: Sequence[Scene], **kwargs: Any) -> None:
        kwargs.setdefault("source", "invivo")
        kwargs.setdefault("with_partner", False)
        super().__init__(scenes, **kwargs)


PAIR2_KEYS = ("image2", "K0", "K2", "R_02", "t_02")


def collate_pairs(samples: list[dict[str, Any]]) -> dict[str, Any]:
    """Stack a list of samples. Keys of the second view are stacked over the samples that have one, and
    ``index2`` (B2,) says which samples those are, so mixed in-vivo / robotic batches need no padding."""
    sizes = {tuple(s["image0"].shape) for s in samples}
    if len(sizes) > 1:
        raise ValueError(f"samples of one batch must share (C, H, W); got {sorted(sizes)}")
    batch: dict[str, Any] = {}
    for key in ("image0", "image1", "H_01"):
        batch[key] = torch.stack([s[key] for s in samples])
    for key in ("source", "scene", "frame0"):
        batch[key] = [s[key] for s in samples]
    with_pair = [i for i, s in enumerate(samples) if "image2" in s]
    batch["index2"] = torch.tensor(with_pair, dtype=torch.long)
    if with_pair:
        for key in PAIR2_KEYS:
            batch[key] = torch.stack([samples[i][key] for i in with_pair])
        batch["frame2"] = [samples[i]["frame2"] for i in with_pair]
    return batch


class PairConcat(Dataset):
    """Concatenation of pair datasets that passes ``(index, epoch)`` keys through (torch's ConcatDataset
    only takes plain integer indices)."""

    def __init__(self, datasets: Sequence[PairDataset]) -> None:
        self.datasets = list(datasets)
        self.offsets = np.cumsum([0, *(len(d) for d in self.datasets)])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def __getitem__(self, key: SampleKey) -> dict[str, Any]:
        index, epoch = key if isinstance(key, tuple) else (key, 0)
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} samples")
        which = int(np.searchsorted(self.offsets, index, side="right")) - 1
        return self.datasets[which][(int(index - self.offsets[which]), epoch)]
