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

import yaml

from .atomic import atomic_torch_save, atomic_write_text
from .checkpoints import CheckpointError, load_network, reference_checkpoint
from .checkpoints.files import monitor_in_name
from .checkpoints.reference import REFERENCE_MODEL_YAML, reference_model_yaml
from .config_checks import positive_int
from .evaluation.detectors import CHECKPOINT_HELP
from .models import HyKeyNet

OPSET = 18  # onnx_export.OPSET, without importing the exporter before it is asked for


def export_reference(checkpoint: str | Path, out: str | Path) -> Path:
    """Write ``checkpoint``'s network in the release's layout; returns the checkpoint file written.

    ``out`` a folder (``out/hykey``): the release's folder, ``train_hykey.yaml`` (the model YAML the reference
    code takes the widths from) and the checkpoint in the nested folders of its monitor,
    ``hykey-epoch=EEE-val/metrics/mean=S.ckpt`` (S the source's own score where its name holds one, else 0).
    ``out`` a ``.ckpt`` file: that file, with ``train_hykey.yaml`` beside it. Every file is written atomically."""
    loaded = load_network(checkpoint)
    network = loaded.network
    if not isinstance(network, HyKeyNet) or network.view is not None:
        what = type(network).__name__ + (" on a reduced input" if getattr(network, "view", None) else "")
        raise CheckpointError(f"{loaded.path}: the release's layout holds a HyKeyNet on the 16 bands; this "
                              f"checkpoint's network is a {what}")
    ckpt = reference_checkpoint(network, epoch=loaded.epoch)
    out = Path(out)
    if out.suffix == ".ckpt":
        folder, file = out.parent, out
    else:
        score = monitor_in_name(loaded.path) or 0.0
        folder, file = out, out / f"hykey-epoch={loaded.epoch:03d}-val" / "metrics" / f"mean={score:.4f}.ckpt"
    written = atomic_torch_save(ckpt, file)
    atomic_write_text(folder / REFERENCE_MODEL_YAML, yaml.safe_dump(reference_model_yaml(ckpt), sort_keys=False))
    return written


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
