"""``python -m hykey_lit.evaluate``: the evaluation command (``hykey_lit.commands.evaluate``); the benchmark is
the library's ``hykey_lit.evaluation``, its tables ``hykey_lit.evaluation.tables``."""

from .commands.evaluate import cli, detector_groups, main
from .evaluation.tables import TABLE_COLUMNS, differences_table, format_table

__all__ = ["TABLE_COLUMNS", "cli", "detector_groups", "differences_table", "format_table", "main"]

if __name__ == "__main__":
    cli()
