"""``python -m hykey_lit.fit``: train, then test the best checkpoint and print the test table.

With no arguments it runs ``configs/demo.yaml``: the built-in synthetic data (generated once into a cache
folder), a CPU-sized network, a few minutes on a laptop, W&B offline. ``--config paper.yaml`` (a packaged
config name or any path) runs the paper's recipe. Every option can be overridden (``--model.weights.epi 0``,
``--data.batch_size 8``); ``--print_config`` shows the resolved configuration.

All outputs of a run go under ``<runs_dir>/<run_name>/``: checkpoints (best k by ``val/score`` and
``last.ckpt``), the resolved config, the W&B offline run, CSV logs and the test metrics table.
The run itself is the library's ``hykey_lit.training.run_fit``.
"""

from __future__ import annotations

import sys

from ..training.run import run_fit


def main(args: list[str] | None = None) -> dict[str, float] | None:
    """The command line entry point; returns the test metrics (None when not tested)."""
    return run_fit(list(sys.argv[1:] if args is None else args)).test_results


def cli() -> None:
    """``python -m hykey_lit.fit`` and ``hykey-fit``: ``main`` inside the error boundary (``hykey_lit.cli``)."""
    from ..cli import run_command

    try:
        run_command(lambda: main() and None)
    except KeyboardInterrupt:
        print("\ninterrupted: resume with --ckpt_path last", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    cli()
