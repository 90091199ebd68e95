"""``python -m hykey_lit.data.convert``: another name of ``python -m hykey_lit.convert`` (the converter has its own
package, above the data formats it writes; its command is ``hykey_lit.commands.convert``)."""

if __name__ == "__main__":
    from ..commands.convert import cli

    cli()
