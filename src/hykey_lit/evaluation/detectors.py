"""Detectors under evaluation: a checkpoint of ``fit`` (HyKey, HS-ALIKE, HSSPN) or OpenCV's SIFT / ORB on a
pseudo-RGB rendering of the cube. Each is an ``EvaluatedDetector``: it detects ``Features`` and matches them
with ``hykey_lit.match`` (cosine for float descriptors, Hamming for ORB's bits)."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import torch

from ..config_checks import ConfigError
from ..data import BandStats
from ..features import Features, match
from ..viz import pseudo_rgb


class EvaluatedDetector(Protocol):
    """What the benchmark, ``infer`` and ``track`` ask of a detector."""

    name: str
    modality: str  # "hsi": it reads the cubes; "rgb": the registered RGB camera frames
    stack_rgb: bool  # the views are the bands with the RGB frame stacked after them (a ``camera`` model)
    band_stats: BandStats | None  # the normalisation it was trained with (None: the data's own)
    radiometric: bool
    path: Path | None  # the checkpoint file (None: a classical detector)

    def identity(self) -> dict[str, Any]:
        """Everything that decides its detections (the prediction cache's key)."""
        ...

    def detect(self, cubes: list[torch.Tensor]) -> list[Features]:
        ...

    def match(self, f0: Features, f1: Features) -> np.ndarray:
        ...


class LearnedDetector:
    """A checkpoint file or folder of ``python -m hykey_lit.fit`` or of the HyKey release; MNN matching of unit
    descriptors."""

    def __init__(self, checkpoint: str | Path, top_k: int = 1024, device: str = "cpu",
                 subpixel: str = "auto") -> None:
        from ..detector import Detector
        from ..models.base import KEYPOINT_REFINEMENTS

        if subpixel not in KEYPOINT_REFINEMENTS:
            raise ConfigError(f"--subpixel {subpixel!r}: one of {', '.join(KEYPOINT_REFINEMENTS)}")
        self.detector = Detector(checkpoint, device=device, top_k=top_k)
        self.detector.network.subpixel = subpixel
        try:  # resolved: "auto" is the network's own
            self.subpixel = self.detector.network.keypoint_refinement()
        except ValueError as err:
            raise ConfigError(f"{checkpoint}: --{err}") from None
        self.network, self.path, self.layout = self.detector.network, self.detector.path, self.detector.layout
        # the normalisation the network was trained with (None: the file does not say, e.g. a released one)
        self.band_stats = self.detector.band_stats if self.detector.stats_from_checkpoint else None
        self.radiometric = self.detector.radiometric
        self.top_k, self.device, self.modality = top_k, device, "hsi"
        tested = self.detector.hyper_parameters.get("eval_top_k")  # fit's test budget, where the file records it
        self.tested_top_k = tested if isinstance(tested, int) and not isinstance(tested, bool) else None
        self.bf16 = False  # bf16 autocast of the network on a GPU (``evaluate --protocol reference``)
        view = getattr(self.network, "view", None)
        # model.input camera: the views are the bands with the registered RGB camera frame stacked after them
        self.stack_rgb = view is not None and getattr(view, "kind", None) == "camera"
        # fit's run and checkpoint names (a run's checkpoints/ folder too: labelled by the file it chose, so two
        # checkpoints of one run are told apart); else a folder's name, or the file's
        given = Path(checkpoint)
        run = self.path.parent.parent.name if self.path.parent.name == "checkpoints" else None
        self.name = f"{run}-{self.path.stem}" if run else given.name if given.is_dir() else self.path.stem

    def identity(self) -> dict[str, Any]:
        digest = hashlib.sha1(self.path.read_bytes()).hexdigest()[:16]
        # a setting at its default adds no key: caches written before the setting existed stay valid
        return {"kind": "checkpoint", "sha1": digest, "top_k": self.top_k, **({"bf16": True} if self.bf16 else {}),
                **({"subpixel": self.subpixel} if self.subpixel != "soft-argmax" else {})}

    @torch.inference_mode()
    def detect(self, cubes: list[torch.Tensor]) -> list[Features]:
        device_type = torch.device(self.device).type
        with torch.autocast(device_type, dtype=torch.bfloat16, enabled=self.bf16 and device_type == "cuda"):
            found = self.detector.detect(torch.stack(cubes))
        return [Features(f.keypoints.astype(np.float64), f.descriptors, f.scores, f.image_size) for f in found]

    def match(self, f0: Features, f1: Features) -> np.ndarray:
        return match(f0, f1)


class ClassicalDetector:
    """SIFT or ORB (OpenCV) on the grey level of the pseudo-RGB (597/532/459 nm) rendering of the cube, or with
    ``modality="rgb"`` on the scene's registered RGB frames (``sift-rgb``, ``orb-rgb``).

    SIFT descriptors are L2-normalised and matched by mutual nearest cosine; ORB's binary descriptors by
    mutual nearest Hamming distance (the same rule as OpenCV's cross-checked brute-force matcher)."""

    def __init__(self, kind: str, top_k: int = 1024, modality: str = "hsi") -> None:
        if kind not in ("sift", "orb"):
            raise ValueError(f"unknown classical detector {kind!r}: sift or orb")
        if modality not in ("hsi", "rgb"):
            raise ValueError(f"modality must be hsi or rgb, got {modality!r}")
        self.kind, self.top_k, self.modality = kind, top_k, modality
        self.name = kind if modality == "hsi" else f"{kind}-rgb"
        self.stack_rgb, self.band_stats, self.radiometric, self.path = False, None, False, None
        self._cv = cv2.SIFT_create(nfeatures=top_k) if kind == "sift" else cv2.ORB_create(nfeatures=top_k)

    def identity(self) -> dict[str, Any]:
        return {"kind": self.kind, "modality": self.modality, "top_k": self.top_k, "opencv": cv2.__version__}

    def detect(self, cubes: list[torch.Tensor]) -> list[Features]:
        out = []
        for cube in cubes:
            if cube.shape[0] == 3:  # a registered RGB frame in [0, 1]
                rgb = (cube.clamp(0, 1) * 255).to(torch.uint8).permute(1, 2, 0).numpy()
            else:
                rgb = pseudo_rgb(cube)
            grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
            kps, desc = self._cv.detectAndCompute(grey, None)
            points = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
            responses = np.array([k.response for k in kps], dtype=np.float32)
            if desc is None:
                desc = np.zeros((0, 128), np.float32) if self.kind == "sift" else np.zeros((0, 32), np.uint8)
            if self.kind == "sift":
                desc = desc / np.maximum(np.linalg.norm(desc, axis=1, keepdims=True), 1e-12)
            out.append(Features(points, desc, responses, (int(cube.shape[-2]), int(cube.shape[-1]))))
        return out

    def match(self, f0: Features, f1: Features) -> np.ndarray:
        return match(f0, f1)


CLASSICAL = ("sift", "orb", "sift-rgb", "orb-rgb")
CHECKPOINT_HELP = "a checkpoint file or folder (fit's or the release's)"
DETECTOR_HELP = ("a classical detector: sift, orb (the cube's pseudo-RGB), sift-rgb, orb-rgb (the registered RGB "
                 "frames)")


def add_detector_options(parser: argparse.ArgumentParser, detector_help: str = DETECTOR_HELP,
                         choices: list[str] | None = None) -> argparse._MutuallyExclusiveGroup:
    """``--checkpoint CKPT`` or ``--detector NAME`` (one of them required): the one spelling of every command;
    returns the group, to which a command may add its own alternatives (``evaluate --compare``)."""
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--checkpoint", help=CHECKPOINT_HELP)
    group.add_argument("--detector", choices=choices, help=detector_help)
    return group


def detector_option(checkpoint: str | None, detector: str | None, prog: str) -> str:
    """The detector that ``--checkpoint`` or ``--detector`` names, the one spelling of every command; a checkpoint
    given to ``--detector`` (the former spelling of evaluate and track) still works, with a notice."""
    if checkpoint is not None:
        return checkpoint
    assert detector is not None
    if detector.lower() not in CLASSICAL:
        print(f"notice: {prog} --detector {detector}: a checkpoint is given with --checkpoint (--detector names a "
              "classical detector; a checkpoint there still works for this release)")
    return detector


def add_subpixel_option(parser: argparse.ArgumentParser) -> None:
    """``--subpixel``, the one spelling of evaluate and track."""
    from ..models.base import KEYPOINT_REFINEMENTS

    parser.add_argument("--subpixel", choices=KEYPOINT_REFINEMENTS, default="auto",
                        help="a checkpoint's sub-pixel placement of its keypoints at test time: auto (its learned "
                             "refinement from the quadratic vertex where it has one, else soft-argmax), soft-argmax "
                             "(DKD's, the paper's), quadratic (the log score's parabola at each peak), learned (the "
                             "refinement from the soft-argmax, as trained) or quadratic-learned")


def make_detector(spec: str, top_k: int = 1024, device: str = "cpu",
                  subpixel: str = "auto") -> LearnedDetector | ClassicalDetector:
    """``sift``, ``orb`` (on the cube's pseudo-RGB), ``sift-rgb``, ``orb-rgb`` (registered RGB) or a checkpoint
    (``subpixel``: its keypoints' placement, ``models/base.py``, ``KEYPOINT_REFINEMENTS``)."""
    name = spec.lower()
    if name in CLASSICAL:
        return ClassicalDetector(name.removesuffix("-rgb"), top_k, modality="rgb" if name.endswith("-rgb") else "hsi")
    return LearnedDetector(spec, top_k, device, subpixel)
