"""``python -m hykey_lit.track``: the tracking command (``hykey_lit.commands.track``); tracking itself is the
library's ``hykey_lit.evaluation.tracking``, also importable here."""

from .commands.track import cli, main
from .evaluation.tracking import SURVIVAL_AGES, Track, add_drift, chain_tracks, median_drift, survival, track_scene

__all__ = ["SURVIVAL_AGES", "Track", "add_drift", "chain_tracks", "cli", "main", "median_drift", "survival",
           "track_scene"]

if __name__ == "__main__":
    cli()
