"""The exact shortcuts of the fast training path against the computations they replace (float64)."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from hykey_lit import HyKeyNet
from hykey_lit.cpu_backend import conv3x3_grads, spectral_conv
from hykey_lit.cpu_backend.cpu_conv import conv3x3
from hykey_lit.cpu_backend.descriptor_field import HeadDescriptorField
from hykey_lit.cpu_backend.spectral_conv import kept_taps, spectral_windows
from hykey_lit.models import sample_descriptors


def reference_windows(x: torch.Tensor) -> torch.Tensor:
    """Band-major (B, D, H, W, C) -> (B * D_out, H, W, 3 * C) by zero-padding the band axis and striding."""
    b, d, h, w, c = x.shape
    padded = F.pad(x, (0, 0, 0, 0, 0, 0, 1, 1))  # one zero band on each side
    d_out = (d - 1) // 2 + 1
    bands = [torch.stack([padded[:, 2 * o + k] for k in range(3)], dim=3) for o in range(d_out)]
    return torch.stack(bands, dim=1).reshape(b * d_out, h, w, 3 * c)


@pytest.mark.parametrize("bands", [1, 2, 3, 4, 5, 8, 16])
def test_spectral_windows_equal_padded_band_triplets(bands: int) -> None:
    torch.manual_seed(bands)
    x = torch.rand(2, bands, 3, 4, 2, dtype=torch.float64, requires_grad=True)
    taps = kept_taps(bands)
    full = reference_windows(x).view(-1, 3, 2)[:, list(taps)].reshape(2 * ((bands - 1) // 2 + 1), 3, 4, -1)
    ours = spectral_windows(x)
    assert torch.equal(ours, full)
    # the dropped taps only ever saw zero padding
    dropped = [k for k in range(3) if k not in taps]
    assert all(reference_windows(x).view(-1, 3, 2)[:, k].abs().sum() == 0 for k in dropped)
    assert torch.autograd.gradcheck(spectral_windows, (x,))
    g = torch.randn_like(ours)
    (a,) = torch.autograd.grad((ours * g).sum(), x)
    (b,) = torch.autograd.grad((full * g).sum(), x)
    assert torch.allclose(a, b)


@pytest.mark.parametrize(("c_in", "c_out"), [(5, 4), (18, 1)])  # (18, 1): the few-output-channel input gradient
def test_conv3x3_matches_conv2d_with_gradients(c_in: int, c_out: int) -> None:
    torch.manual_seed(0)
    x = torch.rand(2, c_in, 9, 11, dtype=torch.float64).contiguous(memory_format=torch.channels_last)
    x.requires_grad_()
    weight = torch.randn(c_out, c_in, 3, 3, dtype=torch.float64, requires_grad=True)
    bias = torch.randn(c_out, dtype=torch.float64, requires_grad=True)
    ours, ref = conv3x3(x, weight, bias), F.conv2d(x, weight, bias, padding=1)
    assert ours.grad_fn is not None and "Conv3x3" in type(ours.grad_fn).__name__
    assert torch.allclose(ours, ref)
    g = torch.randn_like(ref)
    grads = torch.autograd.grad((ours * g).sum(), (x, weight, bias))
    for a, b in zip(grads, torch.autograd.grad((ref * g).sum(), (x, weight, bias))):
        assert torch.allclose(a, b, atol=1e-10)
    assert grads[0].is_contiguous(memory_format=torch.channels_last)  # as the input: no reorder where it is summed
    with torch.no_grad():  # inference takes the library kernel directly
        assert torch.allclose(conv3x3(x, weight, bias), ref)


@pytest.mark.parametrize(("shape", "block_pixels"), [
    ((2, 5, 7, 3, 4), 10),  # (N, H, W, C_in, C_out): more output channels, the input is unfolded
    ((2, 5, 7, 6, 2), 10),  # fewer: the output gradient is unfolded
    ((3, 4, 4, 3, 5), 1000),  # one block of all images
    ((1, 1, 1, 2, 3), 4),  # a single pixel: every tap but the centre reads padding
    ((2, 9, 3, 4, 4), 3),  # one row per block
    ((4, 2, 6, 5, 3), 13),  # two images per block, the last block short
])
def test_blocked_gradients_equal_autograd_of_conv2d(shape: tuple[int, ...], block_pixels: int) -> None:
    n, h, w, c_in, c_out = shape
    torch.manual_seed(sum(shape))
    x = torch.randn(n, c_in, h, w, dtype=torch.float64)
    weight = torch.randn(c_out, c_in, 3, 3, dtype=torch.float64, requires_grad=True)
    bias = torch.randn(c_out, dtype=torch.float64, requires_grad=True)
    x.requires_grad_()
    g = torch.randn(n, c_out, h, w, dtype=torch.float64)
    ref_x, ref_w, ref_b = torch.autograd.grad((F.conv2d(x, weight, bias, padding=1) * g).sum(), (x, weight, bias))
    g_nhwc, x_nhwc = g.permute(0, 2, 3, 1).contiguous(), x.detach().permute(0, 2, 3, 1)
    grad_w, grad_b = conv3x3_grads.conv3x3_weight_grad(g_nhwc, x_nhwc, c_in, True, block_pixels)
    assert grad_w.shape == weight.shape
    assert torch.allclose(grad_w, ref_w, atol=1e-12) and torch.allclose(grad_b, ref_b, atol=1e-12)
    assert conv3x3_grads.conv3x3_weight_grad(g_nhwc, x_nhwc, c_in, False, block_pixels)[1] is None
    grad_x = conv3x3_grads.conv3x3_input_grad(g_nhwc, weight.detach(), block_pixels)
    assert torch.allclose(grad_x.permute(0, 3, 1, 2), ref_x, atol=1e-12)


def _points(b: int, n: int, h: int, w: int) -> torch.Tensor:
    pts = torch.rand(b, n, 2, dtype=torch.float64) * torch.tensor([w - 1.0, h - 1.0], dtype=torch.float64)
    pts[0, 0] = torch.tensor([w - 1.0 - 1e-3, h - 1.0 - 1e-3])  # last pixel: neighbours off the map
    pts[0, 1] = torch.tensor([0.3, 0.2])  # first pixel: the conv's zero padding
    pts[1, 0] = torch.tensor([5.5, 3.5])  # on the edge of the invalid corner below: 3 valid neighbours
    pts[1, 1] = torch.tensor([2.5, 1.5])  # inside it
    return pts


@pytest.mark.parametrize("training", [True, False])
def test_sparse_descriptors_equal_the_dense_map_with_gradients(training: bool) -> None:
    torch.manual_seed(1)
    net = HyKeyNet(channels=(8, 16, 32), dim=16).double().train(training)
    x = torch.rand(2, 16, 70, 90, dtype=torch.float64)
    x[1, :, :4, :6] = 0  # invalid pixels: zero descriptors there
    state = {k: v.clone() for k, v in net.state_dict().items()}
    params = list(net.parameters())
    pts = _points(2, 60, 70, 90).requires_grad_()
    dense_out = net(x)
    dense = sample_descriptors(dense_out["descriptors"], pts)
    g = torch.randn_like(dense)
    dense_grads = torch.autograd.grad((dense * g).sum() + dense_out["scores"].sum(), [pts, *params])
    net.load_state_dict(state)  # the batch statistics moved in the first forward
    sparse_out = net(x, sparse_descriptors=True)
    assert isinstance(sparse_out["descriptors"], HeadDescriptorField)
    assert sparse_out["descriptors"].shape == (2, 16, 70, 90)
    sparse = sample_descriptors(sparse_out["descriptors"], pts)
    assert torch.allclose(sparse_out["scores"], dense_out["scores"], atol=1e-12)
    assert torch.allclose(sparse, dense, atol=1e-12)
    assert (sparse[1, 0] != 0).any() and (sparse[1, 1] == 0).all()
    sparse_grads = torch.autograd.grad((sparse * g).sum() + sparse_out["scores"].sum(), [pts, *params])
    for (name, _), a, b in zip([("points", None), *net.named_parameters()], dense_grads, sparse_grads):
        assert torch.allclose(a, b, atol=1e-9), name


def test_descriptor_field_split_follows_the_views() -> None:
    torch.manual_seed(2)
    net = HyKeyNet(channels=(4, 8, 8), dim=8).double().eval()
    x = torch.rand(3, 16, 32, 40, dtype=torch.float64)
    pts = _points(3, 20, 32, 40)
    with torch.no_grad():
        field = net(x, sparse_descriptors=True)["descriptors"]
        whole = field.sample(pts)
        parts = [f.sample(p) for f, p in zip(field.split([1, 2]), torch.split(pts, [1, 2]))]
    assert torch.allclose(torch.cat(parts), whole)


def test_plain_implementation_returns_the_dense_map() -> None:
    net = HyKeyNet(channels=(4, 8, 8), dim=8, implementation="plain").eval()
    with torch.no_grad():
        out = net(torch.rand(1, 16, 32, 32), sparse_descriptors=True)
    assert isinstance(out["descriptors"], torch.Tensor) and out["descriptors"].shape == (1, 8, 32, 32)


@pytest.mark.parametrize(("bands", "channels", "block_pixels"), [
    (2, 4, 5),  # blocks of one row: every row block of every image
    (5, 4, 1000),  # blocks of several whole images
    (8, 4, 20),
    (8, 1, 20),  # fewer input channels (3 x 1) than output ones: the input windows are the unfolded operand
])
def test_spectral_conv_saving_its_input_equals_stack_then_conv(bands: int, channels: int, block_pixels: int,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(conv3x3_grads, "_BLOCK_PIXELS", block_pixels)
    torch.manual_seed(bands)
    x = torch.rand(3, bands, 6, 7, channels, dtype=torch.float64, requires_grad=True)
    taps = kept_taps(bands)
    weight = torch.randn(5, channels * len(taps), 3, 3, dtype=torch.float64, requires_grad=True)
    bias = torch.randn(5, dtype=torch.float64, requires_grad=True)
    ours = spectral_conv._SpectralConv.apply(x, weight, bias, taps)
    windows = reference_windows(x).view(-1, 6, 7, 3, channels)[..., list(taps), :].flatten(3)
    ref = F.conv2d(windows.permute(0, 3, 1, 2), weight, bias, padding=1)
    assert torch.allclose(ours, ref)
    g = torch.randn_like(ref)
    for a, b in zip(torch.autograd.grad((ours * g).sum(), (x, weight, bias)),
                    torch.autograd.grad((ref * g).sum(), (x, weight, bias))):
        assert torch.allclose(a, b, atol=1e-10)


@pytest.mark.parametrize(("low", "full", "keep", "block"), [
    ((5, 8), (17, 29), (17, 29), 32),  # one block; non-integer scales
    ((10, 16), (40, 64), (40, 64), 8),  # several blocks per axis, scale 4
    ((4, 8), (32, 64), (30, 61), 8),  # scale 8, an eval crop (its edge is the zero padding)
    ((20, 32), (80, 128), (43, 70), 16),  # a crop that ends inside a block
])
@pytest.mark.parametrize("align_corners", [True, False])
def test_conv_of_upsampled_equals_conv_of_the_upsampled_map(low: tuple[int, int], full: tuple[int, int],
                                                             keep: tuple[int, int], block: int,
                                                             align_corners: bool) -> None:
    from hykey_lit.cpu_backend.upsampled_conv import conv3x3_of_upsampled

    torch.manual_seed(sum(low))
    f = torch.rand(2, 3, *low, dtype=torch.float64, requires_grad=True)
    weight = torch.randn(5, 3, 3, 3, dtype=torch.float64, requires_grad=True)
    rows, cols = min(keep[0], full[0]), min(keep[1], full[1])
    up = F.interpolate(f, size=full, mode="bilinear", align_corners=align_corners)[..., :rows, :cols]
    ref = F.conv2d(up, weight, padding=1)
    ours = conv3x3_of_upsampled(f, weight, full, (rows, cols), block=block, align_corners=align_corners)
    assert ours.shape == ref.shape
    assert torch.allclose(ours, ref, atol=1e-12)
    g = torch.randn_like(ref)
    assert all(torch.allclose(a, b, atol=1e-11) for a, b in zip(
        torch.autograd.grad((ours * g).sum(), (f, weight)), torch.autograd.grad((ref * g).sum(), (f, weight))))
