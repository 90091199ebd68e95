"""``python -m hykey_lit.data.convert`` moved to ``python -m hykey_lit.convert`` (its own package, above the data
formats it writes); this name keeps working and runs it. Loaded by name, as the data layer imports nothing above
it (docs/architecture.md)."""

from __future__ import annotations

import importlib
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """``hykey_lit.convert.main``."""
    return importlib.import_module("hykey_lit.convert").main(argv)


if __name__ == "__main__":
    from ..cli import run_command

    run_command(main)
