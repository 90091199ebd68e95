"""``export --onnx``: the network and its detector as one ONNX graph that onnxruntime runs with the dense maps
within 1e-4 of PyTorch and the same keypoints, at sizes other than the one it was traced at."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hykey_lit import HyKeyNet, load_detector
from hykey_lit.checkpoints import CheckpointError
from hykey_lit.data import open_scene
from hykey_lit.export import main as export_main

ort = pytest.importorskip("onnxruntime")


@pytest.mark.slow
def test_the_onnx_graph_gives_pytorchs_maps_and_keypoints_at_any_size(tiny_data: dict, tmp_path: Path) -> None:
    from helpers import write_released_checkpoint

    torch.manual_seed(3)
    network = HyKeyNet(channels=(4, 8, 8), dim=8)
    for module in network.modules():  # batch-norm statistics away from the identity, as a trained network's
        if isinstance(module, (torch.nn.BatchNorm2d, torch.nn.BatchNorm3d)):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 2.0)
    checkpoint = write_released_checkpoint(tmp_path / "hykey.ckpt", network)
    out = export_main([str(checkpoint), "--onnx", str(tmp_path / "hykey.onnx"), "--top-k", "64"])
    assert out == tmp_path / "hykey.onnx" and not list(tmp_path.glob(".*"))  # no partial file left
    session = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["cube"]
    assert [o.name for o in session.get_outputs()][:3] == ["scores", "descriptors", "keypoints"]

    detector = load_detector(checkpoint, top_k=64)
    scene = open_scene(sorted(Path(tiny_data["robotic"]).iterdir())[0])
    full = torch.stack([scene.cube(i) for i in range(2)])
    for h, w in ((32, 32), (48, 32), (40, 64), (48, 64)):  # traced at 64 x 96: any size (padded in the graph)
        cube = full[..., :h, :w].contiguous()
        scores, descriptors, keypoints, kp_scores, kp_descriptors, valid = session.run(None, {"cube": cube.numpy()})
        with torch.no_grad():
            dense = detector.network(cube)
        np.testing.assert_allclose(scores, dense["scores"].numpy(), atol=1e-4)
        np.testing.assert_allclose(descriptors, dense["descriptors"].numpy(), atol=1e-4)
        found = detector.detect(cube)
        for b in range(cube.shape[0]):
            ours = found[b]
            theirs = keypoints[b][valid[b]]
            assert len(theirs) == len(ours["keypoints"]) > 0
            order_a, order_b = np.lexsort(theirs.T), np.lexsort(ours["keypoints"].T)
            np.testing.assert_allclose(theirs[order_a], ours["keypoints"][order_b], atol=1e-3)
            np.testing.assert_allclose(kp_scores[b][valid[b]][order_a], ours["scores"][order_b], atol=1e-4)
            np.testing.assert_allclose(kp_descriptors[b][valid[b]][order_a], ours["descriptors"][order_b], atol=1e-4)


def test_export_refuses_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(CheckpointError, match=".*nothing.ckpt"):
        export_main([str(tmp_path / "nothing.ckpt"), "--onnx", str(tmp_path / "x.onnx")])
    with pytest.raises(SystemExit):
        export_main([str(tmp_path / "nothing.ckpt"), "--to", "reference"])
    assert "--to reference needs the folder to write" in capsys.readouterr().err
