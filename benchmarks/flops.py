"""Floating-point operations of HyKeyNet, for the cost estimates of docs/reproduce_paper.md.

    python benchmarks/flops.py [--height 272 --width 512]

Counts with ``torch.utils.flop_counter.FlopCounterMode`` on the plain layers (``implementation="plain"``,
the path a GPU runs): one forward of one image, and one forward + backward, at the paper's widths and at the
demo's. A training step of the paper's recipe is batch 6 with three views for the 3 robotic samples and two
for the 3 in-vivo ones: 15 images forward and backward; evaluating a frame is 3 forwards (I0, I1, I2). The
losses and DKD are left out (well under 1% of the network's operations).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).parent))

from _measure import preset_widths, widths_label
from hykey_lit import HyKeyNet


def _preset_networks() -> dict[str, dict]:
    """The paper's and the demo's HyKeyNet widths, from the packaged configs, by their labels."""
    networks = {}
    for name in ("paper", "demo"):
        channels, dim = preset_widths(name)
        networks[widths_label(name, channels, dim)] = {"channels": channels, "dim": dim}
    return networks


WIDTHS = _preset_networks()
IMAGES_PER_STEP = 15  # batch 6: 3 robotic samples x (I0, I1, I2) + 3 in-vivo x (I0, I1)


def count(net: HyKeyNet, x: torch.Tensor, backward: bool) -> int:
    with FlopCounterMode(display=False) as counter:
        out = net(x)
        if backward:
            (out["scores"].sum() + out["descriptors"].sum()).backward()
    return counter.get_total_flops()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--height", type=int, default=272)
    parser.add_argument("--width", type=int, default=512)
    args = parser.parse_args()
    x = torch.rand(1, 16, args.height, args.width) * 0.6 + 0.2
    print(f"| network at {args.height}x{args.width} | forward GFLOP / image | forward + backward GFLOP / image "
          f"| training step GFLOP (15 images) |")
    print("|---|---|---|---|")
    for name, widths in WIDTHS.items():
        net = HyKeyNet(**widths, implementation="plain")
        forward = count(net.eval(), x, backward=False)
        both = count(net.train(), x, backward=True)
        print(f"| {name} | {forward / 1e9:.1f} | {both / 1e9:.1f} | {IMAGES_PER_STEP * both / 1e9:.0f} |")


if __name__ == "__main__":
    main()
