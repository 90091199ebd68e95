"""The network and its detector as one ONNX graph (``python -m hykey_lit.export CKPT --onnx OUT.onnx``).

The graph takes a normalised cube ``cube`` (B, C, H, W) in [0, 1], any H, W >= 16 (padded inside the graph to the
network's multiple of 32, as ``HyKeyNet`` pads), and returns the dense maps and DKD's keypoints as far as ONNX carries
them: max-pool NMS, the border, top-k, the soft-argmax and a learned refinement (``HyKeyNet(refine_radius=...)``:
bilinear patches and small convolutions) are all ordinary operators.

Outputs: ``scores`` (B, 1, H, W), ``descriptors`` (B, D, H, W) unit norm (both zero outside the validity mask),
``keypoints`` (B, K, 2) pixels (x, y), ``keypoint_scores`` (B, K), ``keypoint_descriptors`` (B, K, D) and
``keypoint_valid`` (B, K) bool: K = top_k points per image, of which those with ``keypoint_valid`` are the
detections (``Detector.detect`` keeps exactly those). The plain layers are exported (the CPU kernels are this
project's, not ONNX's); the batch and the image size are dynamic.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .checkpoints import CheckpointError, load_network
from .models.base import DenseKeypointNet
from .models.dkd import sample_descriptors
from .models.masking import CUBE_BANDS, intensity_mask

OPSET = 18
OUTPUTS = ("scores", "descriptors", "keypoints", "keypoint_scores", "keypoint_descriptors", "keypoint_valid")


class ExportableDetector(nn.Module):
    """``network``'s dense maps and top-k DKD in one forward without Python-side branching on the input."""

    def __init__(self, network: DenseKeypointNet, top_k: int) -> None:
        super().__init__()
        self.network, self.top_k = network, top_k

    def forward(self, cube: Tensor) -> tuple[Tensor, ...]:
        net = self.network
        # as ``DenseKeypointNet.pad_and_mask``, but padded unconditionally: its ``if pad_h or pad_w`` would freeze
        # the traced size's answer into the graph
        valid = intensity_mask(cube[:, :CUBE_BANDS], net.mask_min, net.mask_max)
        x = net.view(cube) if net.view is not None else cube
        h, w = x.shape[-2:]
        multiple = net.pad_multiple
        x = F.pad(x, (0, (multiple - w % multiple) % multiple, 0, (multiple - h % multiple) % multiple))
        maps = net.finish(*net.dense(x), valid)
        if net.refinement is not None:  # what a learned refinement reads beside the scores (as ``HyKeyNet.forward``)
            maps["input"] = x[..., :h, :w]
        found = net.placed_keypoints(maps, self.top_k)
        descriptors = sample_descriptors(maps["descriptors"], found.keypoints)
        return maps["scores"], maps["descriptors"], found.keypoints, found.scores, descriptors, found.valid


def export_onnx(network: DenseKeypointNet, out: str | Path, top_k: int = 1024,
                example_size: tuple[int, int] = (64, 96)) -> Path:
    """Write the ONNX graph (``OPSET``) of ``network`` with ``top_k`` keypoints per image to ``out``, written
    beside the target and renamed when complete."""
    from .atomic import atomic_path

    bands = network.view.input_bands if network.view is not None else network.bands
    implementation = getattr(network, "implementation", None)
    if implementation is not None:
        network.implementation = "plain"
    model = ExportableDetector(network, top_k).eval()
    example = torch.rand(1, bands, *example_size)
    batch = torch.export.Dim("batch", min=1)
    height, width = torch.export.Dim("height", min=16, max=8192), torch.export.Dim("width", min=16, max=8192)
    try:
        with atomic_path(Path(out)) as partial, torch.no_grad():
            program = torch.onnx.export(model, (example,), dynamo=True, opset_version=OPSET,
                                        input_names=["cube"], output_names=list(OUTPUTS),
                                        dynamic_shapes={"cube": {0: batch, 2: height, 3: width}},
                                        verbose=False)
            program.save(str(partial), external_data=False)
    finally:
        if implementation is not None:
            network.implementation = implementation
    return Path(out)


def export_onnx_file(checkpoint: str | Path, out: str | Path, top_k: int = 1024) -> Path:
    """Write ``checkpoint``'s network and detector as ONNX (``onnx_export.py``)."""
    try:
        import onnxscript  # noqa: F401 - the exporter needs it
    except ImportError as exc:
        raise CheckpointError(f"--onnx needs {exc.name}: pip install -e \".[export]\"") from exc
    return export_onnx(load_network(checkpoint).network, out, top_k=top_k)
