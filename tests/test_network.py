"""HyKeyNet: the paper's layers, shapes, masking, and every implementation equal to the plain layers."""

from __future__ import annotations

import pytest
import torch

from hykey_lit import HyKeyNet
from hykey_lit.models import intensity_mask


def count_trainable(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad)


def test_paper_parameter_count() -> None:
    net = HyKeyNet()
    assert count_trainable(net) == 1_266_465
    # docs/protocol.md, Network: per-part counts and the BN running-stat buffers
    assert [count_trainable(s) for s in net.stages] == [28_704, 166_272, 664_320]
    head = sum(count_trainable(m) for m in (net.head_conv, net.head_bn, net.out_conv))
    assert head == 407_169
    buffers = sum(b.numel() for n, b in net.named_buffers() if "running" in n)
    assert buffers == 1_152


@pytest.mark.parametrize("size", [(272, 512), (100, 130), (64, 64)])
def test_output_shapes_and_mask(size: tuple[int, int]) -> None:
    net = HyKeyNet(channels=(8, 16, 32), dim=32).eval()
    h, w = size
    x = torch.rand(2, 16, h, w) * 0.5 + 0.2
    x[0, :, : h // 4] = 0.0  # dark: outside the field stop
    x[1, :, :, : w // 5] = 1.0  # saturated glare
    with torch.no_grad():
        out = net(x)
    assert out["scores"].shape == (2, 1, h, w)
    assert out["descriptors"].shape == (2, 32, h, w)
    valid = out["valid"]
    assert torch.equal(valid, intensity_mask(x))
    assert not valid[0, :, : h // 4].any() and not valid[1, :, :, : w // 5].any()
    assert torch.all(out["scores"][~valid.expand_as(out["scores"])] == 0)
    assert torch.all(out["descriptors"].norm(dim=1)[~valid[:, 0]] == 0)
    norms = out["descriptors"].norm(dim=1)[valid[:, 0]]
    assert torch.allclose(norms, torch.ones_like(norms), atol=1e-5)
    assert out["scores"].min() >= 0 and out["scores"].max() <= 1


def test_intensity_mask_bounds_are_inclusive() -> None:
    x = torch.tensor([0.0, 0.01, 0.5, 0.95, 0.96]).view(1, 1, 1, 5).expand(1, 16, 1, 5)
    assert intensity_mask(x).view(-1).tolist() == [False, True, True, True, False]


def _outputs(net: HyKeyNet, implementation: str, x: torch.Tensor) -> dict[str, torch.Tensor]:
    net.implementation = implementation
    return net(x)


VARIANTS = [{}, {"upsample": "pixel-centres"}, {"full_resolution": True}]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("implementation", ["auto", "cpu"])
def test_every_implementation_equals_plain_in_eval(implementation: str, variant: dict) -> None:
    net = HyKeyNet(**variant).eval()
    x = torch.rand(1, 16, 100, 130)
    with torch.no_grad():
        plain, other = _outputs(net, "plain", x), _outputs(net, implementation, x)
    assert (other["scores"] - plain["scores"]).abs().max() < 1e-4
    assert (other["descriptors"] - plain["descriptors"]).abs().max() < 1e-4


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("implementation", ["auto", "cpu"])
def test_every_implementation_equals_plain_in_training_float64(implementation: str, variant: dict) -> None:
    # Batch statistics amplify float32 rounding at initialisation; in float64 the paths are one function.
    torch.manual_seed(1)
    net = HyKeyNet(channels=(8, 16, 32), dim=16, implementation=implementation, **variant).double().train()
    plain_net = HyKeyNet(channels=(8, 16, 32), dim=16, implementation="plain", **variant).double().train()
    plain_net.load_state_dict(net.state_dict())
    x = torch.rand(2, 16, 70, 90, dtype=torch.float64)
    out, plain = net(x), plain_net(x)
    assert (out["scores"] - plain["scores"]).abs().max() < 1e-9
    (out["scores"].sum() + out["descriptors"][:, :3].sum()).backward()
    (plain["scores"].sum() + plain["descriptors"][:, :3].sum()).backward()
    for (name, a), b in zip(net.named_parameters(), plain_net.parameters()):
        assert torch.allclose(a.grad, b.grad, rtol=1e-6, atol=1e-9), name
    # the running statistics move identically too
    for (name, a), b in zip(net.named_buffers(), plain_net.buffers()):
        assert torch.allclose(a.double(), b.double()), name


def test_former_fast_name_is_the_cpu_kernels_with_a_warning() -> None:
    with pytest.warns(DeprecationWarning, match='"cpu"'):
        net = HyKeyNet(channels=(4, 8, 8), dim=8, implementation="fast")
    assert net.implementation == "cpu" and net.uses_cpu_kernels(torch.zeros(1))
    with pytest.raises(ValueError, match="implementation must be one of"):
        HyKeyNet(implementation="cudnn")
    auto = HyKeyNet(channels=(4, 8, 8), dim=8)
    assert auto.implementation == "auto" and auto.uses_cpu_kernels(torch.zeros(1))
    assert not auto.uses_cpu_kernels(torch.zeros(1, device="meta"))  # any other device: the plain layers


@pytest.mark.parametrize("bands", [1, 3, 8])
def test_other_band_counts(bands: int) -> None:
    net = HyKeyNet(bands=bands, channels=(4, 8, 8), dim=8).eval()
    x = torch.rand(1, bands, 40, 48)
    with torch.no_grad():
        cpu, plain = _outputs(net, "cpu", x), _outputs(net, "plain", x)
    assert cpu["scores"].shape == (1, 1, 40, 48)
    assert (cpu["scores"] - plain["scores"]).abs().max() < 1e-5
    assert (cpu["descriptors"] - plain["descriptors"]).abs().max() < 1e-5


@pytest.mark.parametrize("shape", [(16, 32, 32), (1, 8, 32, 32), (1, 16, 32, 32, 1), (1, 16, 0, 32)])
def test_wrong_input_shape_is_a_clear_error(shape: tuple[int, ...]) -> None:
    net = HyKeyNet(channels=(4, 8, 8), dim=8)
    with pytest.raises(ValueError, match="HyKeyNet"):
        net(torch.rand(*shape))


def test_seed_fixes_the_initialisation() -> None:
    def build(seed: int) -> torch.Tensor:
        torch.manual_seed(seed)
        return torch.cat([p.detach().flatten() for p in HyKeyNet(channels=(8, 16, 32), dim=16).parameters()])

    assert torch.equal(build(123), build(123)) and not torch.equal(build(123), build(124))


def test_plain_path_compiles_without_graph_breaks() -> None:
    """The path that runs on CUDA (the plain layers) is one graph for torch.compile (checked on CPU tensors)."""
    import torch._dynamo

    net = HyKeyNet(channels=(4, 8, 8), dim=8, implementation="plain").eval()
    torch._dynamo.reset()
    explanation = torch._dynamo.explain(net)(torch.rand(1, 16, 64, 96))
    assert explanation.graph_break_count == 0 and explanation.graph_count == 1, explanation.break_reasons


def test_sync_batchnorm_conversion_reaches_every_batch_norm(monkeypatch: pytest.MonkeyPatch) -> None:
    """After SyncBatchNorm.convert_sync_batchnorm (Lightning's sync_batchnorm) every one of the 7 batch norms runs
    in a training forward, on both paths. (PyTorch's SyncBatchNorm runs on GPUs only: here its forward is that
    of a local batch norm, with a call counter.)"""
    from torch.nn.modules.batchnorm import _BatchNorm

    calls: list[str] = []

    def local_forward(self: torch.nn.SyncBatchNorm, x: torch.Tensor) -> torch.Tensor:
        calls.append(self.name)
        return _BatchNorm.forward(self, x)

    monkeypatch.setattr(torch.nn.SyncBatchNorm, "_check_input_dim", lambda self, x: None)
    monkeypatch.setattr(torch.nn.SyncBatchNorm, "forward", local_forward)
    for implementation in ("plain", "cpu"):
        net = torch.nn.SyncBatchNorm.convert_sync_batchnorm(HyKeyNet(channels=(4, 8, 8), dim=8,
                                                                      implementation=implementation)).train()
        names = [n for n, m in net.named_modules() if isinstance(m, torch.nn.SyncBatchNorm)]
        for n, m in net.named_modules():
            m.name = n
        assert len(names) == 7
        calls.clear()
        net(torch.rand(2, 16, 32, 32))
        assert sorted(calls) == sorted(names), implementation


def test_detect_interface() -> None:
    net = HyKeyNet(channels=(8, 16, 32), dim=16).eval()
    x = torch.rand(2, 16, 64, 96) * 0.6 + 0.2
    with torch.no_grad():
        found = net.detect(x, top_k=50)
    assert len(found) == 2
    for item in found:
        n = item["keypoints"].shape[0]
        assert 0 < n <= 50
        assert item["scores"].shape == (n,) and item["dispersity"].shape == (n,)
        assert item["descriptors"].shape == (n, 16)
        assert torch.allclose(item["descriptors"].norm(dim=1), torch.ones(n), atol=1e-5)
        kp = item["keypoints"]
        assert (kp[:, 0] >= 0).all() and (kp[:, 0] <= 95).all() and (kp[:, 1] <= 63).all()


@pytest.mark.parametrize("implementation", ["plain", "cpu"])
def test_pixel_centre_upsampling_shifts_every_map_with_the_input(implementation: str) -> None:
    """A cube shifted by 8 px (one pixel of the 1/8 map) gives the same scores and descriptors shifted by 8 px,
    away from the borders, with pixel-centre upsampling; the paper's align-corners maps are stretched against
    the pixels they pooled, so the shifted cube's maps differ by more than rounding."""
    torch.manual_seed(3)
    x = torch.rand(1, 16, 160, 192, dtype=torch.float64) * 0.5 + 0.25
    shifted = torch.roll(x, shifts=(8, 16), dims=(-2, -1))
    errors = {}
    for upsample in ("pixel-centres", "align-corners"):
        net = HyKeyNet(channels=(4, 8, 8), dim=8, upsample=upsample, implementation=implementation).double().eval()
        with torch.no_grad():
            a, b = net(x), net(shifted)
        # 56 px (more than the receptive field's radius) from any border or seam of the roll
        inner = (slice(None), slice(None), slice(56, 104), slice(56, 120))
        moved = (slice(None), slice(None), slice(64, 112), slice(72, 136))
        errors[upsample] = max((b[k][moved] - a[k][inner]).abs().max().item() for k in ("scores", "descriptors"))
    assert errors["pixel-centres"] < 1e-9
    assert errors["align-corners"] > 1e-4


def test_the_paper_network_keeps_its_arguments_and_refuses_other_conventions() -> None:
    assert "upsample" not in HyKeyNet(channels=(4, 8, 8), dim=8).init_args  # the paper's checkpoints as they were
    assert HyKeyNet(channels=(4, 8, 8), dim=8, upsample="pixel-centres").init_args["upsample"] == "pixel-centres"
    with pytest.raises(ValueError, match="upsample must be one of"):
        HyKeyNet(upsample="nearest")
    full = HyKeyNet(channels=(4, 8, 8), dim=8, full_resolution=True)
    assert full.init_args["full_resolution"] is True and full.head_conv.in_channels == 4 + 4 + 8 + 8


@pytest.mark.parametrize("implementation", ["plain", "cpu"])
def test_the_full_resolution_path_adds_to_the_paper_head(implementation: str) -> None:
    """The full-resolution map enters the head's first convolution as extra input channels: with their weights
    zero the network is the paper's with the same other weights (to float rounding), with the paper's weights."""
    torch.manual_seed(5)
    paper = HyKeyNet(channels=(4, 8, 8), dim=8, implementation=implementation).double().eval()
    full = HyKeyNet(channels=(4, 8, 8), dim=8, implementation=implementation, full_resolution=True).double().eval()
    state = paper.state_dict()
    weight = state["head_conv.weight"]
    state["head_conv.weight"] = torch.cat([torch.zeros_like(weight[:, :4]), weight], dim=1)  # full map first
    full.load_state_dict(state)
    x = torch.rand(1, 16, 64, 96, dtype=torch.float64) * 0.6 + 0.2
    with torch.no_grad():
        a, b = paper(x), full(x)
    assert (a["scores"] - b["scores"]).abs().max() < 1e-12
    assert (a["descriptors"] - b["descriptors"]).abs().max() < 1e-12
    state["head_conv.weight"][:, :4] = 0.1  # and the path does change the maps
    full.load_state_dict(state)
    with torch.no_grad():
        assert (full(x)["scores"] - a["scores"]).abs().max() > 1e-3
