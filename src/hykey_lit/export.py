"""``python -m hykey_lit.export``: take a trained network out of the framework.

    python -m hykey_lit.export runs/demo/checkpoints/last.ckpt --onnx OUT.onnx [--top-k 1024]
    python -m hykey_lit.export runs/demo/checkpoints/last.ckpt --to reference OUT.ckpt

``--onnx`` writes the network and its detector as one ONNX graph (opset 18; dynamic batch and image size, padded
in the graph to multiples of 32; ``hykey_lit/onnx_export.py`` lists the inputs and outputs): onnxruntime runs it
with no hykey_lit installed (README). ``--to reference`` writes the network in the HyKey release's checkpoint
layout (its layer names, its widths in ``hyper_parameters``; docs/protocol.md, "Released checkpoints"), for the
reference code and for anything that reads the released files.
Any checkpoint ``load_detector`` reads (fit's or a released one) is accepted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .atomic import atomic_torch_save
from .checkpoints import CheckpointError, load_network, reference_checkpoint
from .config_checks import positive_int
from .models import HyKeyNet

OPSET = 18  # onnx_export.OPSET, without importing the exporter before it is asked for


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


def export_onnx_file(checkpoint: str | Path, out: str | Path, top_k: int = 1024) -> Path:
    """Write ``checkpoint``'s network and detector as ONNX (``onnx_export.py``)."""
    try:
        import onnxscript  # noqa: F401 - the exporter needs it

        from .onnx_export import export_onnx
    except ImportError as exc:
        raise CheckpointError(f"--onnx needs {exc.name}: pip install -e \".[export]\"") from exc
    return export_onnx(load_network(checkpoint).network, out, top_k=top_k)


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.export", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("checkpoint", help="a checkpoint file or folder (fit's or the release's)")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--onnx", metavar="OUT.onnx", help="write an ONNX graph of the network and its detector")
    target.add_argument("--to", choices=["reference"], help="write a checkpoint in this layout (to the file OUT)")
    parser.add_argument("out", nargs="?", help="with --to: the file to write")
    parser.add_argument("--top-k", type=positive_int, default=1024, help="--onnx: keypoints per image (1024)")
    args = parser.parse_intermixed_args(argv)  # ``CKPT --to reference OUT``: the file after the option
    if args.to and not args.out:
        parser.error("--to reference needs the file to write: ... --to reference OUT.ckpt")
    target_path = args.onnx or args.out
    try:
        if args.onnx:
            path = export_onnx_file(args.checkpoint, args.onnx, args.top_k)
        else:
            path = export_reference(args.checkpoint, args.out)
    except CheckpointError as err:
        raise SystemExit(f"error: {err}") from None
    except OSError as err:
        raise SystemExit(f"error: {target_path}: cannot write ({err.strerror or err})") from None
    what = f"ONNX opset {OPSET}, {args.top_k} keypoints per image" if args.onnx else "the HyKey release's layout"
    print(f"wrote {path} ({what})")
    return path


if __name__ == "__main__":
    from .cli import run_command

    run_command(main)
