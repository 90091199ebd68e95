"""HyKey's objective: the weighted loss terms of one batch from one forward pass over every view.

Precision policy (``trainer.precision: bf16-mixed``): the network runs under autocast; everything after it,
keypoint selection and every loss term, runs in float32 with autocast off. bf16 keeps 8 bits of mantissa: a
cosine similarity of 0.99 is stored as 0.9883, which the descriptor and epipolar logits (cos - 1) / 0.1 and the
reliability weight exp((cos - 1) / 0.1) turn into errors of a few percent, and the pixel distances of the
correspondences (hundreds of px) would lose whole pixels.
"""

from __future__ import annotations

import inspect
from collections.abc import Collection, Mapping
from typing import Any

import torch
from torch import Tensor, nn

from .context import LossContext
from .keypoints import KeypointSet, training_keypoints
from .refinement import epipolar_refinement_loss, planar_refinement_loss, refined_detections
from .terms import LOSS_TERMS

# the learned keypoint refinement's loss (``losses/refinement.py``): not one of HyKey's terms and without a weight,
# since no gradient of it reaches the detector (its inputs are detached) and Adam's steps do not scale with it
REFINE = "refine"


def _split(outputs: dict[str, Any], sizes: list[int]) -> list[dict[str, Any]]:
    parts = {k: v.split(sizes) for k, v in outputs.items()}  # tensors and sparse descriptor fields alike
    return [{k: parts[k][i] for k in parts} for i in range(len(sizes))]


def float32_outputs(outputs: dict[str, Any]) -> dict[str, Any]:
    """Network outputs in float32 (tensors and sparse descriptor fields alike; masks stay bool)."""
    return {k: v.float() if (not isinstance(v, Tensor) or v.is_floating_point()) else v for k, v in outputs.items()}


def accepts_sparse_descriptors(network: nn.Module) -> bool:
    """The network can hand out descriptors at points only (``HyKeyNet`` on its CPU kernels), not a dense map."""
    return "sparse_descriptors" in inspect.signature(network.forward).parameters


def uses_epipolar(batch: Mapping[str, Any], epi_weight: float) -> bool:
    """The epipolar term runs on this batch: it is on and the batch has real partners I2."""
    return epi_weight > 0 and batch["index2"].numel() > 0 and "image2" in batch


class HyKeyObjective(nn.Module):
    """The five terms (``terms.LOSS_TERMS``) with their weights; a weight of 0 switches a term off and it is not
    computed. The epipolar weight of a step comes from the caller (the warm-up schedule)."""

    def __init__(self, weights: Mapping[str, float], top_k: int, random_points: bool, gt_threshold: float,
                 refine_jitter_px: float = 0.0) -> None:
        super().__init__()
        self.weights = dict(weights)
        self.top_k, self.random_points, self.gt_threshold = top_k, random_points, gt_threshold
        self.refine_jitter_px = refine_jitter_px
        self.terms = nn.ModuleDict({name: cls() for name, cls in LOSS_TERMS.items()})

    def losses(self, network: nn.Module, batch: dict[str, Any], epi_weight: float, step: int = 0
               ) -> dict[str, Tensor]:
        """Every active term's value; one forward pass covers I0, I1 and (when the epipolar term is on) I2
        (``step``: the training step, which seeds the refinement's jitter)."""
        views = [batch["image0"], batch["image1"]] + ([batch["image2"]] if uses_epipolar(batch, epi_weight) else [])
        # the losses read descriptors at the keypoints only: networks that can skip the dense map do
        sparse = {"sparse_descriptors": True} if accepts_sparse_descriptors(network) else {}
        outputs = _split(network(torch.cat(views), **sparse), [v.shape[0] for v in views])
        return self.from_outputs(network, batch, outputs, epi_weight, step=step)

    def from_outputs(self, network: nn.Module, batch: dict[str, Any], outputs: list[dict[str, Any]],
                     epi_weight: float, terms: Collection[str] | None = None, step: int = 0) -> dict[str, Tensor]:
        """The active terms (or those of ``terms`` among them) from the network outputs of I0, I1 (and I2), in
        float32 with autocast off (the precision policy above)."""
        with torch.autocast(batch["image0"].device.type, enabled=False):
            outputs = [float32_outputs(o) for o in outputs]
            use_epi = uses_epipolar(batch, epi_weight)
            n_random = self.top_k if self.random_points else 0
            radius, temperature = getattr(network, "radius", 2), getattr(network, "temperature", 0.1)
            kps0 = training_keypoints(outputs[0], self.top_k, n_random, radius, temperature)
            kps1 = training_keypoints(outputs[1], self.top_k, n_random, radius, temperature)
            ctx = LossContext(kps0, kps1, outputs[0]["scores"], outputs[1]["scores"], batch["H_01"], self.gt_threshold)
            if use_epi:
                ctx.epi_keypoints0 = kps0.index(batch["index2"].to(kps0.points.device)).only_detected()
                ctx.keypoints2 = training_keypoints(outputs[2], self.top_k, 0, radius, temperature)
                ctx.K0, ctx.K2, ctx.R_02, ctx.t_02 = batch["K0"], batch["K2"], batch["R_02"], batch["t_02"]
            weights = {**self.weights, "epi": epi_weight if use_epi else 0.0}
            losses = {name: term(ctx) for name, term in self.terms.items()
                      if weights[name] > 0 and (terms is None or name in terms)}
            if getattr(network, "refinement", None) is not None and (terms is None or REFINE in terms):
                losses[REFINE] = self.refinement_loss(network, batch, outputs, ctx, kps0, kps1, use_epi, step)
            return losses

    def refinement_loss(self, network: nn.Module, batch: dict[str, Any], outputs: list[dict[str, Any]],
                        ctx: LossContext, kps0: KeypointSet, kps1: KeypointSet, use_epi: bool, step: int) -> Tensor:
        """The learned refinement's loss on this batch's detections (planar pair; real pair once I2 is seen),
        each start moved by a uniform jitter of up to ``refine_jitter_px`` per axis: from a generator of its own,
        seeded by the global seed and the step, so that the detector's random draws (and a resumed run's) stay
        as they were."""
        jitter = self.refine_jitter_px
        generator = torch.Generator().manual_seed(torch.initial_seed() % 2**62 + step) if jitter > 0 else None

        def refined(i: int, kps: KeypointSet) -> Tensor:
            return refined_detections(network.refine, outputs[i], kps, jitter, generator)

        refined0 = refined(0, kps0)
        loss = planar_refinement_loss(ctx, refined0, refined(1, kps1))
        if use_epi:
            assert ctx.epi_keypoints0 is not None and ctx.keypoints2 is not None
            rows = batch["index2"].to(refined0.device)
            refined2 = refined(2, ctx.keypoints2)
            loss = loss + epipolar_refinement_loss(ctx, refined0[rows], refined2)
        return loss

    def total(self, losses: Mapping[str, Tensor], epi_weight: float) -> Tensor | float:
        """The weighted sum (the epipolar term at this step's weight; the refinement's loss unweighted)."""
        weights = {**self.weights, "epi": epi_weight, REFINE: 1.0}
        return sum(weights[name] * value for name, value in losses.items())
