"""``python -m hykey_lit.synth``: the generator command, ``hykey_lit.commands.synth``."""

if __name__ == "__main__":
    from ..commands.synth import cli

    cli()
