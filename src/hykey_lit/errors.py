"""The mark of this project's own refusals (bad data, config, checkpoints, storage): an exception that is a
``Refusal`` carries a one-line message naming the file or key, and every command prints it as that one line
(``hykey_lit.cli``). The classes themselves live where they are raised: ``data.SceneError``,
``config_checks.ConfigError``, ``checkpoints.CheckpointError``, ``sweep.spec.SweepSpecError``."""


class Refusal(Exception):
    """Raised for input this project refuses; the message starts with the file or key."""
