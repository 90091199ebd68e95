"""``python -m hykey_lit.convert``: see ``cli.py``."""

from ..cli import run_command
from .cli import main

run_command(main)
