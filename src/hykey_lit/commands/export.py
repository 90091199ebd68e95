"""``python -m hykey_lit.export``: take a trained network out of the framework.

    python -m hykey_lit.export --checkpoint runs/demo/checkpoints --onnx OUT.onnx [--top-k 1024]
    python -m hykey_lit.export --checkpoint runs/demo/checkpoints --to reference OUT_FOLDER

``--onnx`` writes the network and its detector as one ONNX graph (opset 18; dynamic batch and image size, padded
in the graph to multiples of 32; ``hykey_lit/onnx_export.py`` lists the inputs and outputs): onnxruntime runs it
with no hykey_lit installed (README). ``--to reference`` writes the network as the HyKey release ships it: the
folder with the model YAML (``train_hykey.yaml``, the widths) and the checkpoint in its layout (its layer names,
its widths in ``hyper_parameters``) in its monitor's nested folders (docs/protocol.md, "Released checkpoints"),
for the reference code and for anything that reads the released files; ``OUT.ckpt`` writes that file with the
YAML beside it.
Any checkpoint ``load_detector`` reads (fit's or a released one) is accepted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..checkpoints.release_export import export_reference
from ..cli import command_entry
from ..config_checks import positive_int
from ..evaluation.detectors import CHECKPOINT_HELP

OPSET = 18  # onnx_export.OPSET, without importing the exporter before it is asked for


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.export", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", help=CHECKPOINT_HELP)
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--onnx", metavar="OUT.onnx", help="write an ONNX graph of the network and its detector")
    target.add_argument("--to", choices=["reference"], help="write the release's folder (OUT), or OUT.ckpt with "
                                                            "the model YAML beside it")
    parser.add_argument("paths", nargs="*", metavar="OUT", help="with --to: the folder (or .ckpt file) to write")
    parser.add_argument("--top-k", type=positive_int, default=1024, help="--onnx: keypoints per image (1024)")
    args = parser.parse_intermixed_args(argv)  # ``--checkpoint CKPT --to reference OUT``: the file after the option
    paths = list(args.paths)
    if args.checkpoint is None and paths:  # the former spelling: the checkpoint first, as a positional
        args.checkpoint = paths.pop(0)
        print(f"notice: export {args.checkpoint}: the checkpoint is given with --checkpoint (the positional "
              "spelling still works for this release)")
    if args.checkpoint is None:
        parser.error("the checkpoint to export: --checkpoint CKPT")
    if len(paths) > (1 if args.to else 0):
        parser.error(f"unexpected arguments: {' '.join(paths[1 if args.to else 0:])}")
    args.out = paths[0] if paths else None
    if args.to and not args.out:
        parser.error("--to reference needs the folder to write: ... --to reference OUT_FOLDER")
    target_path = args.onnx or args.out
    try:
        if args.onnx:
            from ..onnx_export import export_onnx_file

            path = export_onnx_file(args.checkpoint, args.onnx, args.top_k)
        else:
            path = export_reference(args.checkpoint, args.out)
    except OSError as err:
        if err.filename is not None:  # the boundary names it
            raise
        raise OSError(err.errno, err.strerror or str(err), str(target_path)) from err
    what = f"ONNX opset {OPSET}, {args.top_k} keypoints per image" if args.onnx else "the HyKey release's layout"
    print(f"wrote {path} ({what})")
    return path


cli = command_entry(main)


if __name__ == "__main__":
    cli()
