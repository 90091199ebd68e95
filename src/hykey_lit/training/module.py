"""HyKeyLitModule: the training step (``losses.HyKeyObjective``), validation and test through the scoring core
(``metrics.scoring``); what a run keeps beside the weights are callbacks (``training/callbacks.py``)."""

from __future__ import annotations

import time
from collections.abc import Collection
from typing import Any

import lightning as L
import numpy as np
import torch
from torch import Tensor, nn

from .. import config_checks as checks
from ..checkpoints import build_network, network_spec
from ..checkpoints.rebuild import load_matching_weights, module_from_checkpoint
from ..estimators import DEFAULT_POSE_ESTIMATOR, DEFAULT_POSE_THRESHOLD_PX
from ..estimators import pose_estimator as make_pose_estimator
from ..geometry import match_mnn
from ..losses import LOSS_TERMS, PAPER_WEIGHTS, EpipolarSchedule
from ..losses.objective import HyKeyObjective
from ..metrics import PlanarMetrics, PoseMetrics
from ..metrics.scoring import PairScores
from ..models import HyKeyNet
from ..models.registry import UnregisteredNetwork, class_path, network_class
from ..models.spectral_input import SpectralInput, input_channels
from .nonfinite import NonFiniteSkip


class HyKeyLitModule(L.LightningModule):
    """Trains a detector-descriptor network with HyKey's loss terms.

    Args:
        network: any module with HyKeyNet's interface (default ``HyKeyNet()``, the paper configuration).
        weights: loss weights by term name (pk, rp, rel, desc, epi); a weight of 0 switches a term off and
            it is not computed. Missing names take the paper's weights (0.5, 1, 1, 5, 0.25).
        epi_warmup_epochs: epochs before the epipolar term switches on (paper: 5); ``null`` = never (noPE).
        epi_ramp_epochs: ramp the epipolar weight linearly over this many epochs after the warm-up (0 = step).
        top_k: detections per image in training (paper 400); as many random points are added when
            ``random_points`` is on.
        eval_top_k: keypoints per image in validation and test (paper evaluation: 1024).
        gt_threshold: ground-truth match distance in px (5).
        lr, weight_decay, warmup_steps: Adam with coupled L2 (the reference's 1e-4) and a linear warm-up.
        init_from: a checkpoint to start from (shape-matching weights only; the two-stage recipe).
        max_nonfinite_in_a_row: a NaN/inf loss skips its step (on every rank at once: the decision is taken
            across ranks); this many in a row stop the run (on every rank at once).
        image_log_every_n_steps: log match figures to the logger every N training steps (0 = never).
        compile: compile the network with ``torch.compile`` (the plain layers that run on a GPU compile
            without graph breaks; the CPU kernels are left to eager mode by ``implementation="auto"``).
        input: what the network sees of the cube (``models/spectral_input.py``): ``hsi`` (the 16 bands),
            ``rgb`` (pseudo-RGB, 3 channels), ``mean`` (1 channel) or ``bands=0,2,...``; the network is built
            with that many input bands, the validity mask stays the cube's.
        pose_estimator, pose_threshold_px: the relative pose's robust estimator in validation and test
            (``hykey_lit.estimators``: ``opencv``, the reference's USAC-MAGSAC, or ``poselib``) and its threshold.
        refine_jitter_px: with a network's learned keypoint refinement (``HyKeyNet(refine_radius=...)``), move
            each training start by a uniform offset of up to this many px per axis before refining it
            (``losses/refinement.py``); 0: from DKD's positions as they are.

    Precision: the losses run in float32 under bf16 autocast (``losses/objective.py``).
    """

    def __init__(
        self,
        network: nn.Module | None = None,
        weights: dict[str, float] | None = None,
        epi_warmup_epochs: float | None = 5,
        epi_ramp_epochs: float = 0.0,
        top_k: int = 400,
        random_points: bool = True,
        eval_top_k: int = 1024,
        gt_threshold: float = 5.0,
        lr: float = 3e-4,
        weight_decay: float = 1e-4,
        warmup_steps: int = 500,
        init_from: str | None = None,
        max_nonfinite_in_a_row: int = 5,
        image_log_every_n_steps: int = 0,
        compile: bool = False,
        input: str = "hsi",
        pose_estimator: str = DEFAULT_POSE_ESTIMATOR,
        pose_threshold_px: float = DEFAULT_POSE_THRESHOLD_PX,
        refine_jitter_px: float = 0.0,
    ) -> None:
        super().__init__()
        self.network = network if network is not None else HyKeyNet()
        try:  # its checkpoints will name it: only a registered network can be rebuilt from a file
            network_class(class_path(type(self.network)), "model.network", "its checkpoints could not be read")
        except UnregisteredNetwork as err:
            raise checks.ConfigError(str(err)) from None
        try:
            channels = input_channels(input)
        except ValueError as err:
            raise checks.ConfigError(str(err)) from err
        if input != "hsi":
            if getattr(self.network, "bands", channels) != channels:  # the same network, on C input channels
                spec = network_spec(self.network)
                spec = {**spec, "init_args": {**spec["init_args"], "bands": channels}}
                self.network = build_network(spec, "model.network")
            self.network.set_input_view(SpectralInput(input))
        unknown = set(weights or {}) - set(LOSS_TERMS)
        if unknown:
            raise checks.ConfigError(f"model.weights: unknown loss terms {sorted(unknown)}; the terms are "
                                     f"{sorted(LOSS_TERMS)}")
        self.weights = {**PAPER_WEIGHTS, **(weights or {})}
        checks.loss_weights("model.weights", self.weights)
        checks.non_negative("model.epi_warmup_epochs", epi_warmup_epochs, allow_none=True)
        checks.non_negative("model.epi_ramp_epochs", epi_ramp_epochs)
        for key, value in (("top_k", top_k), ("eval_top_k", eval_top_k), ("gt_threshold", gt_threshold),
                           ("lr", lr), ("max_nonfinite_in_a_row", max_nonfinite_in_a_row)):
            checks.positive(f"model.{key}", value)
        for key, value in (("weight_decay", weight_decay), ("warmup_steps", warmup_steps),
                           ("image_log_every_n_steps", image_log_every_n_steps)):
            checks.non_negative(f"model.{key}", value)
        self.schedule = EpipolarSchedule(self.weights["epi"], epi_warmup_epochs, epi_ramp_epochs)
        checks.non_negative("model.refine_jitter_px", refine_jitter_px)
        self.objective = HyKeyObjective(self.weights, top_k, random_points, gt_threshold, refine_jitter_px)
        self.estimator = make_pose_estimator(pose_estimator, pose_threshold_px, key="model.pose_estimator")
        self.save_hyperparameters(ignore=["network"])
        self.hparams["network_spec"] = network_spec(self.network)
        self.val_planar, self.val_pose = PlanarMetrics(), PoseMetrics()
        self.test_planar, self.test_pose = PlanarMetrics(), PoseMetrics()
        self.nonfinite = NonFiniteSkip(max_nonfinite_in_a_row)
        self._last_step_time: float | None = None
        if init_from:
            self.load_network_weights(init_from)
        if compile:
            self.network.compile()  # in place: the state dict keeps its keys

    def on_fit_start(self) -> None:
        """An rgb input recovers counts with the data's band stats (saved with the weights)."""
        view = getattr(self.network, "view", None)
        datamodule = getattr(self.trainer, "datamodule", None)
        if view is not None and datamodule is not None and hasattr(datamodule, "band_stats"):
            stats = datamodule.band_stats()
            view.set_band_stats(stats.lo, stats.hi)

    # -- setup (checkpoints/rebuild.py does the work) -----------------------------------------------------
    @classmethod
    def from_checkpoint(cls, path: str, map_location: str | torch.device = "cpu") -> HyKeyLitModule:
        """Rebuild the module (and its network) from a checkpoint of ``fit``."""
        return module_from_checkpoint(cls, path, map_location)

    def load_network_weights(self, path: str) -> None:
        """``model.init_from``: the matching weights of a checkpoint file or folder of either layout."""
        file, loaded, kept = load_matching_weights(self.network, path)
        print(f"init_from {file}: loaded {loaded} tensors" + (f", kept {kept} as initialised" if kept else ""))

    def configure_optimizers(self) -> dict[str, Any]:
        optimizer = torch.optim.Adam(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
        warmup = max(1, self.hparams.warmup_steps)
        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: min(1.0, (step + 1) / warmup))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}

    # -- training ----------------------------------------------------------------------------------------
    def epi_weight(self) -> float:
        batches = self.trainer.num_training_batches if self._trainer is not None else float("inf")
        progress = self.trainer.fit_loop.epoch_loop.batch_progress.current.ready if self._trainer is not None else 0
        fraction = progress / batches if batches and batches != float("inf") else 0.0
        return self.schedule(self.current_epoch + min(fraction, 1.0))

    @property
    def terms(self) -> nn.ModuleDict:
        return self.objective.terms

    @property
    def nonfinite_steps(self) -> int:
        return self.nonfinite.skipped

    def compute_losses(self, batch: dict[str, Any], epi_weight: float) -> dict[str, Tensor]:
        """Every active term's value; one forward pass covers I0, I1 and (when the epipolar term is on) I2."""
        return self.objective.losses(self.network, batch, epi_weight, step=self.global_step)

    def losses_from_outputs(self, batch: dict[str, Any], outputs: list[dict[str, Any]], epi_weight: float,
                            terms: Collection[str] | None = None) -> dict[str, Tensor]:
        """The active terms (or those of ``terms``) from the network outputs of I0, I1 (and I2), in float32."""
        return self.objective.from_outputs(self.network, batch, outputs, epi_weight, terms)

    def training_step(self, batch: dict[str, Any], batch_idx: int) -> Tensor:
        epi_weight = self.epi_weight()
        losses = self.compute_losses(batch, epi_weight)
        total = self.nonfinite.step(self, self.objective.total(losses, epi_weight), losses)
        if total is None:  # skipped on every rank (``training/nonfinite.py``)
            return self.nonfinite.zero_loss(self)
        bsz = batch["image0"].shape[0]
        self.log("train/loss", total, prog_bar=True, batch_size=bsz)
        for name, value in losses.items():
            self.log(f"train/loss/{name}", value, batch_size=bsz)
        self.log("train/weight/epi", epi_weight, batch_size=bsz)
        now = time.perf_counter()
        if self._last_step_time is not None:
            self.log("train/samples_per_sec", bsz / max(now - self._last_step_time, 1e-9), batch_size=bsz)
        self._last_step_time = now
        return total

    def on_after_backward(self) -> None:
        self.nonfinite.after_backward(self)

    def configure_gradient_clipping(self, optimizer: torch.optim.Optimizer, gradient_clip_val: float | None = None,
                                    gradient_clip_algorithm: str | None = None) -> None:
        """As Lightning clips, but a learned keypoint refinement apart from the detector: a norm over both would
        let the refinement's gradients shrink the detector's steps, which then would not train as without it."""
        refinement = getattr(self.network, "refinement", None)
        if refinement is None or not gradient_clip_val:
            self.clip_gradients(optimizer, gradient_clip_val, gradient_clip_algorithm)
            return
        own = {id(p) for p in refinement.parameters()}
        params = [p for group in optimizer.param_groups for p in group["params"]]
        clip = torch.nn.utils.clip_grad_value_ if gradient_clip_algorithm == "value" else torch.nn.utils.clip_grad_norm_
        for part in ([p for p in params if id(p) not in own], [p for p in params if id(p) in own]):
            clip(part, gradient_clip_val)

    # -- validation and test -----------------------------------------------------------------------------
    def _evaluate_batch(self, batch: dict[str, Any], planar: PlanarMetrics, pose: PoseMetrics,
                        rows: list[dict[str, Any]] | None = None) -> None:
        """Metrics of a batch through the one scoring core (``metrics/scoring.py``, as ``evaluate``); with
        ``rows``, one row per pair is appended (the per-pair results of a test)."""
        views = [batch["image0"], batch["image1"]] + ([batch["image2"]] if batch["index2"].numel() else [])
        found = self.network.extract(self.network(torch.cat(views)), self.hparams.eval_top_k)
        b = batch["image0"].shape[0]
        size = (batch["image0"].shape[-2], batch["image0"].shape[-1])
        scores = PairScores(planar.thresholds, corner_error=True, estimator=self.estimator)
        # the pose pairs first: their USAC-MAGSAC runs on CPU threads while the planar pairs are scored
        for j, i in enumerate(batch["index2"].tolist()):
            f0, f2 = found[i], found[2 * b + j]
            m = match_mnn(f0["descriptors"], f2["descriptors"]).cpu().numpy()
            scores.pose(f0["keypoints"].cpu().numpy(), f2["keypoints"].cpu().numpy(), m,  # float32, as RANSAC gets them
                        batch["K0"][j].cpu().numpy(), batch["K2"][j].cpu().numpy(),
                        batch["R_02"][j].double().cpu().numpy(), batch["t_02"][j].double().cpu().numpy(), [pose],
                        kind="pose", source=batch["source"][i], scene=batch["scene"][i],
                        frame0=int(batch["frame0"][i]), frame2=int(batch["frame2"][j]))
        for i in range(b):
            f0, f1 = found[i], found[b + i]
            scores.planar(f0["keypoints"], f1["keypoints"], batch["H_01"][i], size, [planar],
                          descriptors=(f0["descriptors"], f1["descriptors"]), kind="planar",
                          source=batch["source"][i], scene=batch["scene"][i], frame0=int(batch["frame0"][i]))
        planar_rows, pose_rows = scores.resolve()
        if rows is not None:
            rows.extend(planar_rows + pose_rows)

    def on_validation_start(self) -> None:
        # every rank validates with rank 0's batch-norm statistics, the ones its checkpoint holds (without
        # sync_batchnorm each rank's running statistics follow its own batches)
        if self._trainer is not None and self.trainer.world_size > 1 and torch.distributed.is_initialized():
            for buffer in self.network.buffers():
                torch.distributed.broadcast(buffer, src=0)

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        self._evaluate_batch(batch, self.val_planar, self.val_pose)

    def on_test_epoch_start(self) -> None:
        self.test_pairs: list[dict[str, Any]] = []

    def test_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        self._evaluate_batch(batch, self.test_planar, self.test_pose, self.test_pairs)

    def _log_metrics(self, stage: str, planar: PlanarMetrics, pose: PoseMetrics) -> dict[str, float]:
        values = {f"{stage}/planar/{k}": float(v) for k, v in planar.compute().items()}
        parts = [values[f"{stage}/planar/{k}@3"] for k in ("rep", "ms", "mma", "mha")]
        if pose.update_count:  # no real pairs: no pose numbers (not 0%)
            values.update({f"{stage}/pose/{k}": float(v) for k, v in pose.compute().items()})
            parts.append(values[f"{stage}/pose/maa@10"])  # failures count as failures (docs/decisions.md)
        values[f"{stage}/score"] = float(np.mean(parts))
        self.log_dict(values, sync_dist=False)
        planar.reset()
        pose.reset()
        return values

    def on_validation_epoch_end(self) -> None:
        self._log_metrics("val", self.val_planar, self.val_pose)

    def on_test_epoch_end(self) -> None:
        self.test_results = self._log_metrics("test", self.test_planar, self.test_pose)  # rows: TestPairTable
