"""HyKeyDataModule: in-vivo and robotic scenes mixed half-and-half in every training batch."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
import torch
import torch.distributed as dist
from torch.utils.data import DataLoader

from ... import config_checks as checks
from ...config_checks import ConfigError
from ..formats.errors import SceneError
from ..formats.normalisation import BandStats, load_band_stats
from ..formats.scene import Scene, open_scene
from ..formats.splits import read_splits, split_file
from .builtin import builtin_folder, provision
from .datasets import InVivoDataset, PairConcat, PairDataset, RoboticDataset, collate_pairs
from .samplers import MixedBatchSampler, ShardedBatchSampler, evenly_spaced

# the band stats the HyKey release ships beside its split files
RELEASE_BAND_STATS = Path("configs") / "band_stats.npz"


class HyKeyDataModule(L.LightningDataModule):
    """Loaders for training, validation and test.

    Args:
        robotic_root: dataset root with robotic scenes (poses), ``calibration/`` and ``splits/``.
        invivo_root: dataset root with in-vivo scenes (no poses).
        splits_dir: folder of ``train.yaml``/``val.yaml``/``test.yaml`` inside each root.
        batch_size: training batch size per process.
        invivo_fraction: share of in-vivo samples in a training batch (paper 0.5); ignored with one source.
        frames_per_epoch: training frames per epoch over all processes (paper 10,000).
        val_frames: at most this many evenly spaced frames per source for validation (None = all).
        test_frames: likewise for the test split.
        val_batch_size: batch size of validation and test (default ``batch_size``).
        warp: homography preset of I1 (``paper`` or ``harder``).
        augment_strength: photometric strength in training (validation and test use none).
        partner_stride, partner_max_offset: partner draw for I2 in training.
        eval_partner_offset: fixed partner offset in validation and test (paper evaluation: 25).
        band_stats: band statistics file (default: a root's ``configs/band_stats.npz`` as the release ships it,
            else the real camera's raw-count stats).
        radiometric: white/dark calibration to reflectance.
        num_workers: loader processes; pin_memory: None = when CUDA is available.
        seed: seeds warps, augmentations, partners and the batch draw.
        synthetic: with no roots given, use this built-in synthetic preset (``tiny``, ``demo``, ``paper``),
            generated once into ``cache_dir`` (default ``$HYKEY_LIT_CACHE`` or ``~/.cache/hykey_lit``).
        synthetic_seed: seed of the synthetic dataset.
        whole_counts: demosaiced cubes cast back to integer counts, as the release's loader does.
        eval_partner_rule: ``forward`` (``+eval_partner_offset``) or ``larger_motion`` (the release's
            evaluator: of +- the offset, the side with the larger motion).
        with_rgb: every view carries the RGB camera's registered frame after the 16 bands (19 channels), for
            ``model.input: camera``; ``fit`` sets it from ``model.input``.
    """

    def __init__(
        self,
        robotic_root: str | None = None,
        invivo_root: str | None = None,
        splits_dir: str = "splits",
        batch_size: int = 6,
        invivo_fraction: float = 0.5,
        frames_per_epoch: int = 10_000,
        val_frames: int | None = None,
        test_frames: int | None = None,
        val_batch_size: int | None = None,
        warp: str = "paper",
        augment_strength: float = 0.25,
        partner_stride: int = 20,
        partner_max_offset: int = 100,
        eval_partner_offset: int = 25,
        band_stats: str | None = None,
        radiometric: bool = False,
        num_workers: int = 2,
        pin_memory: bool | None = None,
        seed: int = 42,
        synthetic: str | None = None,
        synthetic_seed: int = 0,
        cache_dir: str | None = None,
        whole_counts: bool = False,
        eval_partner_rule: str = "forward",
        with_rgb: bool = False,
    ) -> None:
        super().__init__()
        self._synthetic_dir: Path | None = None
        if robotic_root is None and invivo_root is None:
            if synthetic is None:
                raise ValueError("HyKeyDataModule needs robotic_root, invivo_root or both (or synthetic: demo)")
            self._synthetic_dir = builtin_folder(synthetic, synthetic_seed, cache_dir)
            robotic_root = str(self._synthetic_dir / "robotic")
            invivo_root = str(self._synthetic_dir / "invivo")
        if not 0.0 <= invivo_fraction <= 1.0:
            raise ConfigError(f"data.invivo_fraction: must be in [0, 1], got {invivo_fraction}")
        for key, value in (("batch_size", batch_size), ("frames_per_epoch", frames_per_epoch),
                           ("partner_stride", partner_stride), ("partner_max_offset", partner_max_offset),
                           ("eval_partner_offset", eval_partner_offset)):
            checks.positive(f"data.{key}", value)
        for key, value in (("val_frames", val_frames), ("test_frames", test_frames),
                           ("val_batch_size", val_batch_size)):
            checks.positive(f"data.{key}", value, allow_none=True)
        checks.non_negative("data.augment_strength", augment_strength)
        checks.non_negative("data.num_workers", num_workers)
        self.save_hyperparameters()
        self.roots = {name: Path(root) for name, root in (("invivo", invivo_root), ("robotic", robotic_root))
                      if root is not None}
        self._scenes: dict[tuple[str, str], list[Scene]] = {}

    # -- scenes ------------------------------------------------------------------------------------------
    def prepare_data(self) -> None:
        """Generate the synthetic dataset once (rank 0), if it is the data and not there yet."""
        if self._synthetic_dir is not None:
            provision(self._synthetic_dir, self.hparams.synthetic, self.hparams.synthetic_seed)

    def band_stats_file(self) -> Path | None:
        """``band_stats``, else the release's ``<root>/configs/band_stats.npz`` where a root has one, else None
        (the real camera's raw-count stats, packaged)."""
        if self.hparams.band_stats is not None:
            return Path(self.hparams.band_stats)
        return next((f for root in self.roots.values() if (f := root / RELEASE_BAND_STATS).is_file()), None)

    def band_stats(self) -> BandStats:
        """The per-band normalisation of every scene (``band_stats_file``)."""
        return load_band_stats(self.band_stats_file(), self.hparams.radiometric)

    def scenes(self, source: str, split: str) -> list[Scene]:
        """Opened (validated) scenes of one source and split, cached."""
        key = (source, split)
        if key not in self._scenes:
            self.prepare_data()
            root = self.roots[source]
            if not root.is_dir():
                raise SceneError(root, f"the {source} dataset root is not a folder (data.{source}_root)")
            names = read_splits(root, self.hparams.splits_dir, needed=split)[split]
            stats = self.band_stats()
            kind = "robotic" if source == "robotic" else "invivo"
            missing = [n for n in names if not (root / n).is_dir()]
            if missing:
                raise SceneError(split_file(root, split, self.hparams.splits_dir),
                                 f"lists scene {missing[0]} which is not in {root}")
            self._scenes[key] = [open_scene(root / n, band_stats=stats, radiometric=self.hparams.radiometric,
                                            kind=kind, whole_counts=self.hparams.whole_counts) for n in names]
        return self._scenes[key]

    def dataset(self, source: str, split: str) -> PairDataset:
        training = split == "train"
        hp = self.hparams
        kwargs: dict[str, Any] = {
            "warp": hp.warp,
            "augment_strength": hp.augment_strength if training else 0.0,
            "seed": hp.seed if training else hp.seed + 1,
            "stack_rgb": hp.with_rgb,
        }
        scenes = self.scenes(source, split)
        if not scenes:
            raise SceneError(split_file(self.roots[source], split, hp.splits_dir), "the split lists no scenes")
        if source == "robotic":
            kwargs.update(partner_stride=hp.partner_stride, partner_max_offset=hp.partner_max_offset)
            if not training:
                kwargs.update(partner_offset=hp.eval_partner_offset, partner_rule=hp.eval_partner_rule)
            return RoboticDataset(scenes, **kwargs)
        return InVivoDataset(scenes, **kwargs)

    def setup(self, stage: str | None = None) -> None:
        splits = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("test",)}
        for split in splits.get(stage or "fit", ("train", "val", "test")):
            for source in self.roots:
                self.scenes(source, split)

    # -- loaders -----------------------------------------------------------------------------------------
    def _rank_world(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        if trainer is not None:
            return trainer.global_rank, trainer.world_size
        if dist.is_available() and dist.is_initialized():
            return dist.get_rank(), dist.get_world_size()
        return 0, 1

    def _loader(self, dataset: torch.utils.data.Dataset, batch_sampler: Any) -> DataLoader:
        hp = self.hparams
        pin = torch.cuda.is_available() if hp.pin_memory is None else hp.pin_memory
        return DataLoader(dataset, batch_sampler=batch_sampler, collate_fn=collate_pairs,
                          num_workers=hp.num_workers, pin_memory=pin,
                          persistent_workers=hp.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        sources = list(self.roots)
        datasets = [self.dataset(s, "train") for s in sources]
        fractions = [self.hparams.invivo_fraction if s == "invivo" else 1 - self.hparams.invivo_fraction
                     for s in sources]
        rank, world = self._rank_world()
        sampler = MixedBatchSampler([len(d) for d in datasets], fractions, self.hparams.batch_size,
                                    self.hparams.frames_per_epoch, self.hparams.seed, rank, world)
        return self._loader(PairConcat(datasets), sampler)

    def _eval_loader(self, split: str, limit: int | None) -> DataLoader:
        datasets = [self.dataset(s, split) for s in self.roots]
        indices, offset = [], 0
        for d in datasets:
            indices += [offset + i for i in evenly_spaced(len(d), limit)]
            offset += len(d)
        rank, world = self._rank_world()
        batch = self.hparams.val_batch_size or self.hparams.batch_size
        return self._loader(PairConcat(datasets), ShardedBatchSampler(indices, batch, rank, world))

    def val_dataloader(self) -> DataLoader:
        return self._eval_loader("val", self.hparams.val_frames)

    def test_dataloader(self) -> DataLoader:
        return self._eval_loader("test", self.hparams.test_frames)
