"""The one error of the checkpoints package."""

from ..errors import Refusal


class CheckpointError(ValueError, Refusal):
    """A checkpoint that cannot be used; the message names the file and what is wrong."""
