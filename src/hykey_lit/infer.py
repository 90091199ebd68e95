"""``python -m hykey_lit.infer``: the one-pair command (``hykey_lit.commands.infer``); the pair itself is the
library's ``hykey_lit.evaluation.one_pair.infer_pair``, also importable here."""

from .commands.infer import cli, main
from .evaluation.one_pair import check_image_path, infer_pair

__all__ = ["check_image_path", "cli", "infer_pair", "main"]

if __name__ == "__main__":
    cli()
