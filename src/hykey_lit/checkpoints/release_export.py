"""A network of this project written as the HyKey release ships its weights: the folder with the model YAML and
the checkpoint in the release's layout, nested in its monitor's folders (``python -m hykey_lit.export --to
reference``)."""

from __future__ import annotations

from pathlib import Path

import yaml

from ..atomic import atomic_torch_save, atomic_write_text
from ..models import HyKeyNet
from .errors import CheckpointError
from .files import load_network, monitor_in_name
from .reference import REFERENCE_MODEL_YAML, reference_checkpoint, reference_model_yaml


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
    departures = {k: v for k, v in network.init_args.items() if k in ("full_resolution", "upsample", "refine_radius")}
    if departures:  # the reference code builds the paper's head only: its load would fail on the head's shapes
        raise CheckpointError(f"{loaded.path}: the reference code builds the paper's network, and this one departs "
                              f"from it ({', '.join(f'{k}: {v}' for k, v in departures.items())}); export it with "
                              "--onnx, or train with the paper's head for the release's layout")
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
