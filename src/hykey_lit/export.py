"""``python -m hykey_lit.export``: take a trained network out of the framework.

    python -m hykey_lit.export runs/demo/checkpoints/last.ckpt --to reference OUT.ckpt

``--to reference`` writes the network in the HyKey release's checkpoint layout (its layer names, its widths
in ``hyper_parameters``; docs/protocol.md, "Released checkpoints"), for the reference code and for anything
that reads the released files. Any checkpoint ``load_detector`` reads (fit's or a released one) is accepted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .atomic import atomic_torch_save
from .checkpoints import CheckpointError, load_network, reference_checkpoint
from .models import HyKeyNet


def export_reference(checkpoint: str | Path, out: str | Path) -> Path:
    """Write ``checkpoint``'s network to ``out`` in the release's layout (atomically: a temporary file in the
    same folder, renamed when complete)."""
    loaded = load_network(checkpoint)
    network = loaded.network
    if not isinstance(network, HyKeyNet) or network.view is not None:
        what = type(network).__name__ + (" on a reduced input" if getattr(network, "view", None) else "")
        raise CheckpointError(f"{loaded.path}: the release's layout holds a HyKeyNet on the 16 bands; this "
                              f"checkpoint's network is a {what}")
    ckpt = reference_checkpoint(network, epoch=int(loaded.hyper_parameters.get("epoch", 0) or 0))
    return atomic_torch_save(ckpt, out)


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.export", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", help="a checkpoint file or folder (fit's or the release's)")
    parser.add_argument("--to", choices=["reference"], required=True, help="the layout to write")
    parser.add_argument("out", help="the file to write")
    args = parser.parse_args(argv)
    try:
        path = export_reference(args.checkpoint, args.out)
    except CheckpointError as err:
        raise SystemExit(f"error: {err}") from None
    except OSError as err:
        raise SystemExit(f"error: {args.out}: cannot write ({err.strerror or err})") from None
    print(f"wrote {path} (the HyKey release's checkpoint layout)")
    return path


if __name__ == "__main__":
    from .cli import run_command

    run_command(main)
