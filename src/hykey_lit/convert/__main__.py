"""``python -m hykey_lit.convert``: the converter command, ``hykey_lit.commands.convert``."""

if __name__ == "__main__":
    from ..commands.convert import cli

    cli()
