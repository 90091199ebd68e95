"""``python -m hykey_lit.export``: the export command (``hykey_lit.commands.export``); the exports are the
library's ``hykey_lit.checkpoints.release_export.export_reference`` and ``hykey_lit.onnx_export``."""

from .checkpoints.release_export import export_reference
from .commands.export import cli, main

__all__ = ["cli", "export_reference", "main"]

if __name__ == "__main__":
    cli()
