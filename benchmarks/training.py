"""Training throughput and peak memory at 272x512x16, batch 6 (3 in-vivo + 3 robotic), all five terms on,
against a plain per-image, per-pair implementation of the same step, in the same run.

    python benchmarks/training.py [--device cpu|cuda] [--height 272 --width 512] [--repeats 2]

The plain step is the reference's shape (docs/protocol.md, Losses; docs/decisions.md): the plain layer-by-layer
network, one
forward per image (I0, I1 and I2 once each, batch 1), and the same loss terms evaluated one pair at a time
(DKD again on I0 for its second pair). The batched step is ``HyKeyLitModule.compute_losses``: one forward
of the fast network over all views, descriptors computed only at the sampled points (``HeadDescriptorField``).

On the CPU much of the batched step is the kernel zeroing fresh pages for its large tensors: glibc maps
each one afresh. Both steps run with transparent huge pages for them (importing ``hykey_lit`` sets
``THP_MEM_ALLOC_ENABLE=1``; run with ``THP_MEM_ALLOC_ENABLE=0`` for 4 KB pages), and
``--keep-freed-memory`` runs both with freed memory kept for reuse
(``hykey_lit.cpu_backend.cpu_memory``, as ``fit --keep_freed_memory true``). Peak memory is malloc's allocated
bytes above the start (the resident set where glibc does not report them).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from _fake_data import training_batch
from _measure import measure, print_table
from hykey_lit import HyKeyNet
from hykey_lit.cpu_backend.cpu_memory import keep_freed_memory
from hykey_lit.training import HyKeyLitModule

WEIGHTS = {"pk": 0.5, "rp": 1.0, "rel": 1.0, "desc": 5.0, "epi": 0.25}


def subset(batch: dict, i: int) -> dict:
    """Sample i of a batch as a batch of one (with its second view if it has one)."""
    one = {k: batch[k][i : i + 1] for k in ("image0", "image1", "H_01", "valid0", "valid1")}
    rows = batch["index2"].tolist()
    if i in rows:
        j = rows.index(i)
        one.update({k: batch[k][j : j + 1] for k in ("image2", "valid2", "K0", "K2", "R_02", "t_02")})
        one["index2"] = torch.tensor([0])
    else:
        one["index2"] = torch.zeros(0, dtype=torch.long)
    return one


def plain_step(module: HyKeyLitModule, batch: dict) -> torch.Tensor:
    total = torch.zeros(())
    planar_terms = [n for n in WEIGHTS if n != "epi"]
    for i in range(batch["image0"].shape[0]):
        one = subset(batch, i)
        images = [one["image0"], one["image1"]] + ([one["image2"]] if one["index2"].numel() else [])
        outputs = [module.network(image) for image in images]  # one forward per image, each image once
        losses = module.losses_from_outputs(one, outputs, 0.0, planar_terms)  # pair (I0, I1)
        total = total + sum(WEIGHTS[n] * v for n, v in losses.items())
        if len(outputs) == 3:  # pair (I0, I2): DKD again on I0, as the reference does per pair
            losses = module.losses_from_outputs(one, outputs, WEIGHTS["epi"], ["epi"])
            total = total + WEIGHTS["epi"] * losses["epi"]
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--implementation", default="auto", choices=["auto", "plain", "cpu"],
                        help="HyKeyNet implementation measured against the plain reference (auto: CPU kernels on a "
                             "CPU, plain layers on a GPU)")
    parser.add_argument("--height", type=int, default=272)
    parser.add_argument("--width", type=int, default=512)
    parser.add_argument("--batch", type=int, default=6)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--keep-freed-memory", action="store_true",
                        help="on the CPU, keep freed memory for reuse (as fit --keep_freed_memory true)")
    args = parser.parse_args()
    device = torch.device(args.device)
    kept = device.type == "cpu" and args.keep_freed_memory and keep_freed_memory()
    torch.manual_seed(0)
    batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v
             for k, v in training_batch(args.batch, args.height, args.width).items()}
    fast = HyKeyLitModule(network=HyKeyNet(implementation=args.implementation), weights=WEIGHTS).to(device).train()
    plain = HyKeyLitModule(network=HyKeyNet(implementation="plain"), weights=WEIGHTS).to(device).train()
    plain.load_state_dict(fast.state_dict())
    opt_fast = torch.optim.Adam(fast.parameters(), lr=1e-6)
    opt_plain = torch.optim.Adam(plain.parameters(), lr=1e-6)

    def batched() -> None:
        opt_fast.zero_grad()
        losses = fast.compute_losses(batch, epi_weight=WEIGHTS["epi"])
        sum(WEIGHTS[n] * v for n, v in losses.items()).backward()
        opt_fast.step()

    def per_image() -> None:
        opt_plain.zero_grad()
        plain_step(plain, batch).backward()
        opt_plain.step()

    memory = ", freed memory kept for reuse" if kept else ""
    if device.type == "cpu":
        memory += f", THP_MEM_ALLOC_ENABLE={os.environ.get('THP_MEM_ALLOC_ENABLE')}"
    print(f"device {device}, {args.height}x{args.width}x16, batch {args.batch}, threads {torch.get_num_threads()}"
          f"{memory}", flush=True)
    ours = measure(batched, device, args.repeats)
    print("  measured batched step", flush=True)
    ref = measure(per_image, device, args.repeats)
    print_table(["step", "samples/s", "s/step", "peak MB"], [
        [f"batched (HyKeyLitModule, {args.implementation})", f"{args.batch / ours.seconds:.3f}",
         f"{ours.seconds:.2f}", f"{ours.peak_mb:.0f}"],
        ["plain per-image, per-pair", f"{args.batch / ref.seconds:.3f}", f"{ref.seconds:.2f}", f"{ref.peak_mb:.0f}"],
        ["ratio", f"{ref.seconds / ours.seconds:.2f}x", "", ""],
    ])


if __name__ == "__main__":
    main()
