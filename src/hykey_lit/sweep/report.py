"""``sweep status`` and ``sweep report``: a study as text, as the paper's Table 1 (markdown and LaTeX), as a plot.

The table has one row per grid cell in the sweep file's order (the latest completed trial of the cell), the
terms enabled (``x``), and the report metrics of the file (default: test Rep AUC, MS AUC, mAA@10 in %); in each
metric column the best value is bold and the second underlined, as in the paper.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import optuna
from optuna.trial import FrozenTrial, TrialState

from ..losses.terms import PAPER_WEIGHTS
from ..metrics.intervals import Interval
from ..metrics.table import Cell, Table, ranked_column
from .intervals import cell_interval, difference_interval
from .spec import SCALES, ReportMetric, SweepSpec
from .study import ERROR, cell_of, trials_by_state
from .trial_config import get_dotted, trial_config

TERMS = ("pk", "rp", "rel", "desc", "epi")


@dataclass
class Row:
    name: str
    label: str
    columns: dict[str, str]  # descriptive columns: terms enabled, warm-up, parameter values
    metrics: dict[str, float | None]  # the mean over the cell's replicates
    trial: FrozenTrial | None
    x: float | None = None  # the schedule plot's abscissa (warm-up epochs), None for never / two-stage
    trials: list[FrozenTrial] = field(default_factory=list)  # every finished replicate of the cell
    intervals: dict[str, Interval | None] = field(default_factory=dict)  # 95%, over seeds and test pairs
    differences: dict[str, Interval | None] = field(default_factory=dict)  # paired, against spec.compare_to


def _duration(t: FrozenTrial) -> float:
    if t.datetime_start is None:
        return 0.0
    end = t.datetime_complete or dt.datetime.now()
    return (end - t.datetime_start).total_seconds()


def _latest_complete(study: optuna.Study) -> dict[str, FrozenTrial]:
    out: dict[str, FrozenTrial] = {}
    for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        cell = cell_of(t)
        if cell is not None and (cell not in out or t.number > out[cell].number):
            out[cell] = t
    return out


def _terms(config: dict[str, Any]) -> dict[str, str]:
    marks = {}
    for term in TERMS:
        weight = get_dotted(config, f"model.weights.{term}", PAPER_WEIGHTS[term])
        on = float(weight) > 0
        if term == "epi" and get_dotted(config, "model", {}).get("epi_warmup_epochs", 5) is None:
            on = False  # the schedule never switches it on (HyKey-noPE)
        marks[term] = "x" if on else ""
    return marks


def _metrics(spec: SweepSpec, trial: FrozenTrial | None) -> dict[str, float | None]:
    test = trial.user_attrs.get("test", {}) if trial is not None else {}
    return {m.label: (float(test[m.key]) * m.scale if m.key in test else None) for m in spec.report_metrics}


def _mean_metrics(spec: SweepSpec, trials: list[FrozenTrial]) -> dict[str, float | None]:
    per_trial = [_metrics(spec, t) for t in trials]
    out: dict[str, float | None] = {}
    for m in spec.report_metrics:
        values = [v[m.label] for v in per_trial if v[m.label] is not None]
        out[m.label] = float(sum(values) / len(values)) if values else None
    return out


def table_rows(spec: SweepSpec, study: optuna.Study) -> list[Row]:
    rows: list[Row] = []
    if spec.is_grid:
        done = _latest_complete(study)
        scale = study.user_attrs.get("scale")
        for cell in (c for c in spec.cells if c.replicate == 0):
            replicates = [done[c.name] for c in spec.cells if c.group == cell.name and c.name in done]
            trial = done.get(cell.name) or (replicates[0] if replicates else None)
            # the design of the cell (what its trial ran, or will run)
            config = trial.user_attrs["config"] if trial is not None and "config" in trial.user_attrs else \
                trial_config(spec, scale if scale in SCALES else None, {**cell.overrides, **(cell.then or {})})
            columns: dict[str, str] = {}
            x = None
            if spec.report_layout == "terms":
                columns = _terms(config)
            elif spec.report_layout == "schedule":
                warmup = get_dotted(config, "model.epi_warmup_epochs", 5)
                if cell.then is not None:
                    columns["L_epi from"] = "two-stage"
                elif warmup is None:
                    columns["L_epi from"] = "never"
                else:
                    columns["L_epi from"] = f"epoch {warmup:g}"
                    x = float(warmup)
            row = Row(cell.name, cell.label or cell.name, columns, _mean_metrics(spec, replicates), trial, x,
                      replicates)
            row.intervals = {m.label: cell_interval(m, replicates) if replicates else None for m in spec.report_metrics}
            rows.append(row)
        reference = next((r for r in rows if r.name == spec.compare_to), None)
        for row in rows:
            if reference is not None and row is not reference and row.trials and reference.trials:
                row.differences = {m.label: difference_interval(m, row.trials, reference.trials)
                                   for m in spec.report_metrics}
        return rows
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    trials.sort(key=lambda t: t.value if t.value is not None else 0, reverse=spec.direction == "maximize")
    for t in trials:
        columns = {p.key.split(".")[-1]: f"{t.params[p.key]:.3g}" if isinstance(t.params.get(p.key), float)
                   else str(t.params.get(p.key)) for p in spec.params}
        columns[spec.metric] = f"{t.value:.4f}" if t.value is not None else "-"
        columns["epochs"] = str(t.user_attrs.get("epochs", "-"))
        columns["fit min"] = f"{_fit_minutes(t):.1f}"
        rows.append(Row(f"trial-{t.number}", f"trial {t.number}", columns, _metrics(spec, t), t))
    return rows


def _fit_minutes(t: FrozenTrial) -> float:
    """The trial's training (and test) time: its fit's own clock where recorded, else the trial's span."""
    seconds = t.user_attrs.get("fit_seconds")
    return (float(seconds) if seconds is not None else _duration(t)) / 60


def importances_text(spec: SweepSpec, study: optuna.Study) -> str | None:
    """Optuna's PED-ANOVA importances of the search's parameters for its metric (None before 3 finished trials):
    how much each parameter's distribution in the best trials differs from that in all of them. (Optuna's fANOVA
    needs scikit-learn, which nothing else here does.)"""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if spec.is_grid or len(complete) < 3:
        return None
    # "the best trials" are the top 10% (PED-ANOVA's default), and at least three of them in a small search
    quantile = min(0.5, max(0.1, 3 / len(complete)))
    importances = optuna.importance.get_param_importances(
        study, evaluator=optuna.importance.PedAnovaImportanceEvaluator(target_quantile=quantile))
    best = max(1, round(quantile * len(complete)))
    lines = [f"Parameter importances for {spec.metric} (Optuna's PED-ANOVA over {len(complete)} finished trials, "
             f"normalised to sum to 1: how differently each parameter is spread in the best {best} trials):", "",
             "| parameter | importance |", "|---|---|"]
    lines += [f"| {key} | {value:.3f} |" for key, value in importances.items()]
    return "\n".join(lines)


def _table(rows: list[Row], spec: SweepSpec) -> Table:
    """The report's rows through the one renderer (``metrics.table``)."""
    # Δ columns only where some pair of cells has per-pair results to difference (not a column of dashes)
    with_diff = spec.compare_to is not None and any(d is not None for r in rows for d in r.differences.values())
    if not spec.is_grid:  # a search whose trials are not tested (selection on validation) has no test columns
        spec = replace(spec, report_metrics=tuple(m for m in spec.report_metrics
                                                  if any(r.metrics[m.label] is not None for r in rows)))
    header = (["", *rows[0].columns] if rows else [""]) + [m.label for m in spec.report_metrics]
    if with_diff:
        header += [f"Δ{m.label} vs {spec.compare_to}" for m in spec.report_metrics]
    columns = []
    for m in spec.report_metrics:
        def lead(i: int, j: int, m: ReportMetric = m) -> Interval | None:
            return difference_interval(m, rows[i].trials, rows[j].trials)

        columns.append(ranked_column([r.metrics[m.label] for r in rows], [r.intervals.get(m.label) for r in rows],
                                     lead, missing="-", higher_is_better=m.higher_is_better))
    body: list[list[Cell | str]] = []
    for i, r in enumerate(rows):
        line: list[Cell | str] = [r.label, *r.columns.values(), *(column[i] for column in columns)]
        if with_diff:
            line += ["-" if (d := r.differences.get(m.label)) is None else d.as_difference()
                     for m in spec.report_metrics]
        body.append(line)
    return Table(header, body, labels=1 + (len(rows[0].columns) if rows else 0))


def detectable_difference(spec: SweepSpec, rows: list[Row]) -> str | None:
    """The smallest difference this benchmark resolves: the median half-width of the paired intervals."""
    parts = []
    for m in spec.report_metrics:
        widths = [r.differences[m.label].half_width for r in rows if r.differences.get(m.label) is not None]
        if widths:
            parts.append(f"{m.label} {float(np.median(widths)):.2f}")
    if not parts:
        return None
    return (f"Smallest difference these runs resolve (median half-width of the 95% paired intervals against "
            f"{spec.compare_to}): " + ", ".join(parts) + ". Values: mean ± half-width of the 95% interval over "
            "seeds and test pairs; bold/underline only where a lead's interval excludes zero.")


def markdown_table(spec: SweepSpec, rows: list[Row]) -> str:
    note = detectable_difference(spec, rows)
    return _table(rows, spec).markdown() + ("" if note is None else "\n\n" + note)


def latex_table(spec: SweepSpec, rows: list[Row]) -> str:
    return _table(rows, spec).latex()


def plot(spec: SweepSpec, study: optuna.Study, rows: list[Row], path: Path) -> Path:
    """Metric per trial (bars, in the table's order) and, for a schedule sweep, warm-up epochs vs mAA@10."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    schedule = spec.report_layout == "schedule"
    search = not spec.is_grid
    fig, axes = plt.subplots(1, 2 if schedule or search else 1, figsize=(12 if schedule or search else 8, 4),
                             squeeze=False)
    ax = axes[0, 0]
    colours = ["tab:blue" if r.trial is not None else "lightgrey" for r in rows]
    first = spec.report_metrics[0].label
    if any(r.intervals.get(first) is not None for r in rows):  # replicates with per-pair results: error bars
        values = [r.metrics[first] or 0.0 for r in rows]
        errors = [r.intervals[first].half_width if r.intervals.get(first) is not None else 0.0 for r in rows]
        ax.bar(range(len(rows)), values, color=colours, yerr=errors, capsize=4)
        ax.set_ylabel(f"{first} (mean, 95% interval over seeds and pairs)")
        ax.set_title(f"{study.study_name}: test {first} per cell (grey: not finished)")
    else:
        values = [r.trial.value if r.trial is not None and r.trial.value is not None else 0.0 for r in rows]
        ax.bar(range(len(rows)), values, color=colours)
        ax.set_ylabel(spec.metric)
        ax.set_title(f"{study.study_name}: {spec.metric} per trial (grey: not finished)")
    ax.set_xticks(range(len(rows)), [r.label for r in rows], rotation=35, ha="right", fontsize=8)
    if schedule:
        ax2 = axes[0, 1]
        key = next((m.label for m in spec.report_metrics if "maa@10" in m.key), spec.report_metrics[-1].label)
        pts = sorted((r.x, r.metrics[key]) for r in rows if r.x is not None and r.metrics[key] is not None)
        if pts:
            ax2.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label="warm-up in one run")
        for r in rows:  # never / two-stage have no abscissa: horizontal reference lines
            if r.x is None and r.metrics[key] is not None:
                name = r.columns.get("L_epi from", r.label)
                ax2.axhline(r.metrics[key], linestyle="--", color="tab:red" if name == "never" else "tab:green",
                            label=name)
        ax2.set_xlabel("epochs before L_epi is switched on")
        ax2.set_ylabel(key)
        ax2.set_title("epipolar warm-up")
        ax2.legend(fontsize=8)
    if search:  # what the budget buys: the metric against each trial's training time, pruned trials at their stop
        ax2 = axes[0, 1]
        for state, colour in ((TrialState.COMPLETE, "tab:blue"), (TrialState.PRUNED, "tab:orange")):
            pts = [(_fit_minutes(t), t.value if t.value is not None else max(t.intermediate_values.items())[1])
                   for t in study.get_trials(deepcopy=False, states=(state,))
                   if t.value is not None or t.intermediate_values]
            if pts:
                ax2.scatter([p[0] for p in pts], [p[1] for p in pts], color=colour, label=state.name.lower())
        if spec.trial_minutes is not None:
            ax2.axvline(spec.trial_minutes, linestyle="--", color="grey", label="budget per trial")
        ax2.set_xlabel("minutes of the trial's fit")
        ax2.set_ylabel(spec.metric)
        ax2.set_title("score against time")
        ax2.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def status_text(spec: SweepSpec, study: optuna.Study) -> str:
    trials = study.get_trials(deepcopy=False)
    counts = trials_by_state(study)
    states = ", ".join(f"{k.lower()} {v}" for k, v in sorted(counts.items())) or "no trials"
    lines = [f"study {study.study_name} ({spec.path}): {states}"]
    if spec.is_grid:
        done = _latest_complete(study)
        lines.append(f"grid: {len(done)}/{len(spec.cells)} cells complete")
    else:
        lines.append(f"budget: {sum(counts.values())}/{spec.trials} trials")
    complete = [t for t in trials if t.state == TrialState.COMPLETE and t.value is not None]
    if complete:
        best = max(complete, key=lambda t: t.value if spec.direction == "maximize" else -t.value)
        lines.append(f"best so far: trial {best.number} ({best.user_attrs.get('run_name', '')}) "
                     f"{spec.metric} = {best.value:.4f}; weights {best.user_attrs.get('best_checkpoint')}")
    used = sum(_duration(t) for t in trials)
    lines.append(f"time used: {used / 60:.1f} min of trial time")
    lines.append("")
    lines.append(f"{'#':>4}  {'run':<24} {'state':<9} {'value':>8} {'min':>6}  note")
    for t in trials:
        value = f"{t.value:.4f}" if t.value is not None else "-"
        note = t.user_attrs.get(ERROR) or t.user_attrs.get("skipped") or ""
        if "duplicate_of" in t.user_attrs:
            note = f"duplicate of trial {t.user_attrs['duplicate_of']}"
        if "failed_trial" in t.system_attrs:
            note = (note + f" retry of trial {t.system_attrs['failed_trial']}").strip()
        name = t.user_attrs.get("run_name") or cell_of(t) or ""
        lines.append(f"{t.number:>4}  {name:<24} {t.state.name:<9} {value:>8} {_duration(t) / 60:>6.1f}  {note}")
    return "\n".join(lines)


def write_report(spec: SweepSpec, study: optuna.Study, out_dir: Path, log_wandb: bool = True) -> dict[str, Path]:
    """Write ``table.md``, ``table.tex`` and ``plot.png`` into ``out_dir``; log a W&B summary run."""
    rows = table_rows(spec, study)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"markdown": out_dir / "table.md", "latex": out_dir / "table.tex", "plot": out_dir / "plot.png"}
    paths["markdown"].write_text(markdown_table(spec, rows) + "\n")
    paths["latex"].write_text(latex_table(spec, rows) + "\n")
    importances = importances_text(spec, study)
    if importances is not None:
        paths["importances"] = out_dir / "importances.md"
        paths["importances"].write_text(importances + "\n")
    plot(spec, study, rows, paths["plot"])
    if log_wandb:
        _log_summary_run(spec, study, rows, out_dir, paths["plot"])
    return paths


def _log_summary_run(spec: SweepSpec, study: optuna.Study, rows: list[Row], out_dir: Path, plot_path: Path) -> None:
    import wandb

    from ..training.loggers import wandb_mode

    project = next((get_dotted(r.trial.user_attrs.get("config", {}), "wandb.project") for r in rows
                    if r.trial is not None), None) or "hykey"
    labels = [m.label for m in spec.report_metrics]
    header = ["cell", *(rows[0].columns if rows else []), *labels, *(f"{label} ±95%" for label in labels),
              *(f"Δ{label} vs {spec.compare_to}" for label in labels if spec.compare_to), "replicates", "trial",
              "wandb_run_id", "best_checkpoint"]

    def width(interval: Interval | None) -> float | None:
        return None if interval is None else interval.half_width

    data = [[r.name, *r.columns.values(), *r.metrics.values(), *(width(r.intervals.get(label)) for label in labels),
             *(None if r.differences.get(label) is None else r.differences[label].estimate
               for label in labels if spec.compare_to), len(r.trials), r.trial.number if r.trial else None,
             r.trial.user_attrs.get("wandb_run_id") if r.trial else None,
             r.trial.user_attrs.get("best_checkpoint") if r.trial else None] for r in rows]
    mode = wandb_mode()
    run = wandb.init(project=project, group=study.study_name, job_type="report", name=f"{study.study_name}-report",
                     dir=str(out_dir), mode="offline" if mode == "offline" else mode, reinit="finish_previous")
    try:
        run.log({"report/table": wandb.Table(columns=header, data=data), "report/plot": wandb.Image(str(plot_path))})
    finally:
        run.finish()
