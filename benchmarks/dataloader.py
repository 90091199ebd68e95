"""Data-loader throughput at 272x512x16 (raw 1088x2048 mosaics on disk), beside the network's training step
time at the same size, so that it is visible whether loading keeps up.

    python benchmarks/dataloader.py [--workers 2] [--batches 20] [--no-step]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))

from _fake_data import training_batch, write_fake_dataset
from _measure import measure, print_table
from hykey_lit.data import HyKeyDataModule
from hykey_lit.training import HyKeyLitModule


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--batch", type=int, default=6)
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--no-step", action="store_true", help="skip timing the training step")
    parser.add_argument("--step-batch", type=int, default=2,
                        help="batch of the timed training step (the paper network at batch 6 needs > 24 GB on a CPU)")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        robotic = write_fake_dataset(Path(tmp) / "robotic", True, scenes=2, frames=40)
        invivo = write_fake_dataset(Path(tmp) / "invivo", False, scenes=2, frames=40)
        for workers in sorted({0, args.workers}):
            dm = HyKeyDataModule(robotic_root=str(robotic), invivo_root=str(invivo), batch_size=args.batch,
                                 frames_per_epoch=args.batch * (args.batches + 2), num_workers=workers)
            loader = iter(dm.train_dataloader())
            next(loader), next(loader)  # start the workers
            start = time.perf_counter()
            for _ in range(args.batches):
                next(loader)
            seconds = time.perf_counter() - start
            rows.append([f"loader, {workers} workers", f"{args.batch * args.batches / seconds:.2f}", ""])
            print("  measured", rows[-1][0], rows[-1][1], "samples/s", flush=True)
    if not args.no_step:
        batch = training_batch(args.step_batch, 272, 512)
        module = HyKeyLitModule().train()

        def step() -> None:
            losses = module.compute_losses(batch, epi_weight=0.25)
            sum(module.weights[n] * v for n, v in losses.items()).backward()

        m = measure(step, torch.device("cpu"), repeats=1)
        rows.append([f"training step, batch {args.step_batch} (CPU, paper network)",
                     f"{args.step_batch / m.seconds:.2f}", f"{m.seconds:.1f}"])
    print_table(["what", "samples/s", "s/step"], rows)


if __name__ == "__main__":
    main()
