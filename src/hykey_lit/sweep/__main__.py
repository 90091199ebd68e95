"""``python -m hykey_lit.sweep``: the sweep command, ``hykey_lit.commands.sweep``."""

if __name__ == "__main__":
    from ..commands.sweep import cli

    cli()
