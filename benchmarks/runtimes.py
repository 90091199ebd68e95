"""Frames per second of the network and its detector on this machine's runtimes, as ratios measured in one run.

    python benchmarks/runtimes.py [--threads N] [--repeats 5] [--sizes 160x256 272x512] [--presets demo paper]
        [--heads paper full-resolution]

Rows: eager PyTorch with the CPU kernels (``implementation="auto"`` on a CPU), eager PyTorch with the plain
layers, ``torch.compile`` of the plain layers, and onnxruntime (CPU) on the graph ``export --onnx`` writes; each
at the widths of the packaged demo and paper configs (read from them), batch 1, 1,024 keypoints. The ratio
is against eager PyTorch with the CPU kernels. ``--heads``: the paper's head, and the head with a full-resolution
path (``HyKeyNet(full_resolution=True)``). ``benchmarks/inference.py --runtime onnxruntime`` runs this.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from _measure import preset_widths, print_table, widths_label
from hykey_lit import HyKeyNet
from hykey_lit.onnx_export import ExportableDetector, export_onnx


def _seconds(call: Callable[[], object], repeats: int) -> float:
    call()  # warm-up (and compilation)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


# --heads: the label's suffix and HyKeyNet's arguments
HEADS = {"paper": ("", {}), "full-resolution": (", full-res head", {"full_resolution": True}),
         "full-resolution-refined": (", full-res head, refinement r 2", {"full_resolution": True, "refine_radius": 2})}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--top-k", type=int, default=1024)
    parser.add_argument("--sizes", nargs="+", default=["160x256", "272x512"])
    parser.add_argument("--presets", nargs="+", default=["demo", "paper"], choices=["demo", "paper"],
                        help="the packaged configs whose network widths are timed")
    parser.add_argument("--heads", nargs="+", default=["paper"], choices=sorted(HEADS),
                        help="the head: the paper's, with the full-resolution path, and that with the learned "
                             "keypoint refinement")
    parser.add_argument("--no-compile", action="store_true", help="skip torch.compile (it needs a C++ compiler)")
    args = parser.parse_args(argv)
    import onnxruntime as ort

    torch.set_num_threads(args.threads)
    options = ort.SessionOptions()
    options.intra_op_num_threads = args.threads
    print(f"cpu, {args.threads} threads, torch {torch.__version__}, onnxruntime {ort.__version__}", flush=True)
    rows = []
    for preset, head in ((p, h) for p in args.presets for h in args.heads):
        channels, dim = preset_widths(preset)
        width = widths_label(preset, channels, dim) + HEADS[head][0]
        torch.manual_seed(0)
        net = HyKeyNet(channels=channels, dim=dim, **HEADS[head][1]).eval()
        with tempfile.TemporaryDirectory() as folder:
            path = export_onnx(net, Path(folder) / "net.onnx", top_k=args.top_k)
            session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        plain = ExportableDetector(net, args.top_k)
        for size in args.sizes:
            h, w = (int(v) for v in size.split("x"))
            # one static compilation per size: inductor's dynamic-shape recompilation fails on this graph in
            # torch 2.13 ("ValueRangeError: Invalid ranges"); a fresh compile per shape is what deployment does anyway
            torch._dynamo.reset()
            compiled = None if args.no_compile else torch.compile(plain, dynamic=False)
            x = torch.rand(1, 16, h, w) * 0.8 + 0.1

            def eager_kernels() -> object:
                net.implementation = "auto"
                return net.detect(x, args.top_k)

            def eager_plain() -> object:
                net.implementation = "plain"
                return plain(x)

            def compiled_plain() -> object:
                net.implementation = "plain"
                return compiled(x)

            cases = [("eager, CPU kernels", eager_kernels), ("eager, plain layers", eager_plain)]
            if compiled is not None:
                cases.append(("torch.compile, plain layers", compiled_plain))
            cases.append(("onnxruntime", lambda: session.run(None, {"cube": x.numpy()})))
            base = None
            for name, call in cases:
                with torch.inference_mode():
                    seconds = _seconds(call, args.repeats)
                base = base or seconds
                rows.append([width, size, name, f"{1 / seconds:.2f}", f"{base / seconds:.2f}x"])
                print("  measured", width, size, name, flush=True)
    print()
    print_table(["widths", "size", "runtime", "frames/s", "vs eager CPU kernels"], rows)


if __name__ == "__main__":
    main()
