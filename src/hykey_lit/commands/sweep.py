"""``python -m hykey_lit.sweep run|status|report FILE``: the paper's ablations and open searches with Optuna.

  run FILE [--scale tiny|demo|paper] [--storage URL] [--workers N] [--max-trials N] [--set KEY=VALUE ...]
      create the study (once), queue the grid's cells, run workers until the grid is done or the budget spent.
      Rerun the same command to continue: finished cells are kept, an interrupted trial resumes from last.ckpt.
      On several machines: the same command with one --storage postgresql://... on each.
  status FILE   trials by state, best so far, time used, errors.
  report FILE   the study as the paper's Table 1 (markdown + LaTeX), a PNG plot and a W&B summary run.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ..cli import command_entry
from ..config_checks import ConfigError
from ..sweep.launch import prepare_data, spawn_workers
from ..sweep.preflight import config_problems
from ..sweep.spec import SCALES, SweepSpecError, load_spec
from ..sweep.study import enqueue_grid, enqueue_start, open_study, read_study
from ..sweep.trial_config import parse_sets


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m hykey_lit.sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("run", "worker", "status", "report", "plan"):
        p = sub.add_parser(name, help=argparse.SUPPRESS if name == "worker" else None)
        p.add_argument("file", type=Path, help="a sweep file: ablations/*.yaml or sweeps/*.yaml")
        p.add_argument("--scale", choices=SCALES, default=None,
                       help="base config: tiny (seconds), demo (CPU minutes), paper (GPU); default: the file's base")
        p.add_argument("--storage", default=None, help="Optuna storage URL (default: the file's storage, SQLite)")
        p.add_argument("--replicates", type=int, default=None,
                       help="seeds per grid cell (default: the file's replicates, 1); replicate k is <cell>.r<k>")
        p.add_argument("--cells", default=None, help="only these grid cells, comma-separated (e.g. HyKey,HyKey-noPE)")
        if name in ("run", "worker"):
            p.add_argument("--max-trials", type=int, default=None, help="stop each worker after N trials")
            p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                           help="override a config key in every trial (YAML value), e.g. trainer.max_epochs=2")
        if name == "run":
            p.add_argument("--workers", type=int, default=1, help="parallel worker processes on this machine")
            p.add_argument("--retry-failed", action="store_true", help="queue cells whose trial raised again")
        if name in ("report", "plan"):
            p.add_argument("--compare-to", default=None, metavar="CELL",
                           help="paired differences against this cell (default: the file's report.compare_to)")
        if name == "plan":
            p.add_argument("--detect", type=float, required=True, help="the difference to detect, in the metric's "
                                                                       "reported unit (points of mAA@10: 3)")
            p.add_argument("--metric", default=None, help="a report metric's label (default: the file's first)")
            p.add_argument("--power", type=float, default=0.8)
            p.add_argument("--alpha", type=float, default=0.05)
        if name == "report":
            p.add_argument("--out", type=Path, default=None, help="folder (default: <runs_dir>/<study>/report)")
            p.add_argument("--no-wandb", action="store_true", help="do not log the W&B summary run")
    return parser


def main(argv: list[str] | None = None) -> int:
    import sqlalchemy.exc

    try:
        return _main(argv)
    except (sqlalchemy.exc.SQLAlchemyError, OSError) as err:  # a storage that cannot be reached or written
        reason = " ".join(str(getattr(err, "orig", None) or err).split())[:300]
        print(f"error: the study storage cannot be opened: {reason}", file=sys.stderr)
        return 2


def _sqlite_file(url: str) -> Path | None:
    return Path(url[len("sqlite:///"):]) if url.startswith("sqlite:///") else None


def _main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        spec = load_spec(args.file)
        cells = [c.strip() for c in args.cells.split(",") if c.strip()] if args.cells else None
        spec = spec.expanded(args.replicates, cells)
        sets = parse_sets(getattr(args, "set", []))
        compare_to = getattr(args, "compare_to", None)
        if compare_to is not None:
            names = {c.group for c in spec.cells}
            if compare_to not in names:
                raise SweepSpecError(f"--compare-to {compare_to!r}: not a grid cell; the cells are {sorted(names)}")
            spec = replace(spec, compare_to=compare_to)
    except (SweepSpecError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from ..sweep.report import status_text, write_report
    from ..sweep.worker import work

    if args.command in ("status", "report", "plan"):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)  # no "Using an existing study" line
    if args.command in ("status", "report", "plan"):
        db = _sqlite_file(args.storage or spec.storage)
        if db is not None and not db.exists():  # read-only commands never create a study's database
            print(f"{spec.name}: no study yet ({db} does not exist; `sweep run` creates it)")
            return 0
    if args.command == "status":
        print(status_text(spec, read_study(spec, args.scale, args.storage)))
        return 0
    if args.command == "plan":
        from ..sweep.plan import plan_text

        print(plan_text(spec, read_study(spec, args.scale, args.storage), args.detect, args.metric, args.power,
                        args.alpha))
        return 0
    if args.command == "report":
        study = read_study(spec, args.scale, args.storage)
        out = args.out or Path(spec.runs_dir) / study.study_name / "report"
        paths = write_report(spec, study, out, log_wandb=not args.no_wandb)
        print(paths["markdown"].read_text())
        print("\n".join(f"{k}: {v}" for k, v in paths.items()))
        return 0
    if args.command == "worker":
        work(spec, args.scale, args.storage, sets, args.max_trials)
        return 0
    # run: every cell's config is checked before anything is queued or run
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: at least 1 worker runs the trials")
    problems = config_problems(spec, args.scale, sets)
    if problems:
        print("error: " + "\n       ".join(problems), file=sys.stderr)
        return 2
    # the study and its queue exist before any worker starts
    study = open_study(spec, args.scale, args.storage)
    if spec.is_grid:
        queued = enqueue_grid(study, spec, retry_failed=args.retry_failed)
        print(f"[{study.study_name}] {len(spec.cells)} cells; queued now: {', '.join(queued) or 'none'}")
    elif spec.start_from:
        print(f"[{study.study_name}] start_from: {enqueue_start(study, spec)} trial(s) queued now")
    prepare_data(spec, args)
    code = 0
    if args.workers <= 1:
        work(spec, args.scale, args.storage, sets, args.max_trials)
    else:
        code = spawn_workers(args, args.storage)
    print(status_text(spec, study))
    return code


cli = command_entry(main)


if __name__ == "__main__":
    cli()
