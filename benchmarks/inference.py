"""Inference speed and peak memory of HyKeyNet at 272x512x16, against plain implementations in the same run.

    python benchmarks/inference.py [--device cpu|cuda] [--batches 1 6] [--repeats 3] [--compile]
    python benchmarks/inference.py --runtime onnxruntime [--sizes 160x256 272x512]   # eager / compiled / ORT

Rows: ``net(x)`` (dense maps) and ``net.detect(x)`` (keypoints + descriptors), fp32 and, where the device
supports it, bf16 autocast; beside each, the plain layer-by-layer network (nn.Conv3d, upsample + concat head)
with a per-image detector that unfolds the whole score map. A last block times the detector alone against
kornia's ALIKED DKD on the same score maps. Speed-ups are ratios of medians measured in this run.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from _measure import measure, print_table
from hykey_lit import HyKeyNet
from hykey_lit.models import detect_keypoints
from reference_detector import per_image_dkd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--implementation", default="auto", choices=["auto", "plain", "cpu"],
                        help="HyKeyNet implementation measured against the plain reference (auto: CPU kernels on a "
                             "CPU, plain layers on a GPU)")
    parser.add_argument("--height", type=int, default=272)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 6])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--top-k", type=int, default=1024)
    parser.add_argument("--compile", action="store_true", help="also time torch.compile of the fast network")
    parser.add_argument("--cpu-bf16", action="store_true", help="time bf16 autocast on the CPU too")
    parser.add_argument("--runtime", choices=["torch", "onnxruntime"], default="torch",
                        help="onnxruntime: eager vs compiled PyTorch vs onnxruntime, frames/s (benchmarks/runtimes.py)")
    args, rest = parser.parse_known_args()
    if args.runtime == "onnxruntime":
        from runtimes import main as runtimes_main

        runtimes_main(rest + ["--repeats", str(args.repeats), "--top-k", str(args.top_k)])
        return
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")

    device = torch.device(args.device)
    torch.manual_seed(0)
    if device.type == "cuda":
        torch.backends.cudnn.benchmark = True
        torch.backends.cuda.matmul.allow_tf32 = True
        torch.backends.cudnn.allow_tf32 = True
    fast = HyKeyNet(implementation=args.implementation).to(device).eval()
    plain = HyKeyNet(implementation="plain").to(device).eval()
    plain.load_state_dict(fast.state_dict())
    compiled = torch.compile(fast) if args.compile else None

    precisions = ["fp32"]
    if (device.type == "cuda" and torch.cuda.is_bf16_supported()) or args.cpu_bf16:
        precisions.append("bf16")

    def autocast(precision: str) -> contextlib.AbstractContextManager:
        if precision == "bf16":
            return torch.autocast(device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def plain_detect(x: torch.Tensor) -> list[dict[str, torch.Tensor]]:
        out = plain(x)
        return per_image_dkd(out["scores"].float(), args.top_k)

    rows = []
    print(f"device: {torch.cuda.get_device_name(device) if device.type == 'cuda' else 'cpu'}, "
          f"threads: {torch.get_num_threads()}, torch {torch.__version__}", flush=True)
    for batch in args.batches:
        x = torch.rand(batch, 16, args.height, args.width, device=device) * 0.8 + 0.1
        for precision in precisions:
            cases = [
                ("net(x)", lambda: fast(x), lambda: plain(x)),
                ("net.detect(x)", lambda: fast.detect(x, args.top_k), lambda: plain_detect(x)),
            ]
            if compiled is not None:
                cases.append(("compiled net(x)", lambda: compiled(x), lambda: plain(x)))
            for name, ours, reference in cases:
                with torch.inference_mode(), autocast(precision):
                    if name == "net(x)" and precision == "fp32":
                        diff = (ours()["scores"] - reference()["scores"]).abs().max().item()
                    else:
                        diff = float("nan")
                    m_ours = measure(ours, device, args.repeats)
                    m_ref = measure(reference, device, args.repeats)
                rows.append([
                    name, str(batch), precision,
                    f"{batch / m_ours.seconds:.2f}", f"{m_ours.peak_mb:.0f}",
                    f"{batch / m_ref.seconds:.2f}", f"{m_ref.peak_mb:.0f}",
                    f"{m_ref.seconds / m_ours.seconds:.2f}x",
                    "" if diff != diff else f"{diff:.1e}",
                ])
                print("  measured", name, batch, precision, flush=True)
    print()
    print_table(["call", "batch", "precision", "frames/s", "peak MB", "plain frames/s", "plain peak MB",
                 "speed-up", "max |diff|"], rows)

    # The detector alone on score maps of the network's output size.
    from kornia.feature.aliked.aliked import DKD

    kornia_dkd = DKD(radius=2, top_k=args.top_k).to(device)
    det_rows = []
    for batch in sorted(set(args.batches) | {6}):
        scores = torch.rand(batch, 1, args.height, args.width, device=device)
        ours = measure(lambda: detect_keypoints(scores, args.top_k), device, args.repeats)
        theirs = measure(lambda: kornia_dkd(scores), device, args.repeats)
        loop = measure(lambda: per_image_dkd(scores, args.top_k), device, args.repeats)
        det_rows.append([str(batch), f"{ours.seconds * 1e3:.1f}", f"{theirs.seconds * 1e3:.1f}",
                         f"{loop.seconds * 1e3:.1f}", f"{theirs.seconds / ours.seconds:.2f}x",
                         f"{loop.seconds / ours.seconds:.2f}x"])
    print()
    print_table(["batch", "batched DKD ms", "kornia DKD ms", "per-image DKD ms", "vs kornia", "vs per-image"],
                det_rows)


if __name__ == "__main__":
    main()
