"""The commands: each module parses its command line, calls the library and prints. ``python -m hykey_lit.<name>``
and the ``hykey-<name>`` console scripts run them inside the one error boundary (``hykey_lit.cli``), which turns
the library's typed refusals into one line and exit status 2. A command imports the library, never another
command."""
