"""``sweep plan``: the replicates and test pairs each comparison of a finished (pilot) grid study needs
(``sweep/power.py``), printed as a table."""

from __future__ import annotations

import optuna

from .intervals import shared_values
from .power import Components, detectable, pairs_needed, replicates_needed, variance_components
from .report import table_rows
from .spec import SweepSpec, SweepSpecError


def comparisons(spec: SweepSpec, study: optuna.Study, metric_label: str | None = None
                ) -> list[tuple[str, Components]]:
    """(cell, components of cell - compare_to) for every cell with per-pair results."""
    if not spec.is_grid or not spec.compare_to:
        raise SweepSpecError(f"{spec.path}: sweep plan needs a grid with report.compare_to (or --compare-to)")
    labels = [m.label for m in spec.report_metrics]
    metric = next((m for m in spec.report_metrics if m.label == (metric_label or labels[0])), None)
    if metric is None:
        raise SweepSpecError(f"--metric {metric_label!r}: not a report metric of {spec.path.name}; one of {labels}")
    rows = table_rows(spec, study)
    reference = next((r for r in rows if r.name == spec.compare_to), None)
    if reference is None or not reference.trials:
        raise SweepSpecError(f"{spec.path}: no finished trial of {spec.compare_to!r} to compare with")
    out = []
    for row in rows:
        if row is reference or not row.trials:
            continue
        values = shared_values(metric, row.trials, reference.trials)
        if values is None:
            continue
        out.append((row.name, variance_components(values[0], values[1])))
    if not out:
        raise SweepSpecError(f"{spec.path}: no two cells with per-pair test values (test_pairs.csv) for "
                             f"{metric.label}")
    return out


def plan_text(spec: SweepSpec, study: optuna.Study, delta: float, metric_label: str | None = None,
              power: float = 0.8, alpha: float = 0.05) -> str:
    label = metric_label or spec.report_metrics[0].label
    lines = [f"{study.study_name}: to detect {delta:g} ({label}) against {spec.compare_to} with {100 * power:.0f}% "
             f"power at the {100 * alpha:g}% level",
             "", "| cell | pilot seeds | pairs | difference | sd seed | sd cell x pair | sd residual | detectable now "
                 "| seeds needed | pairs needed at the pilot's seeds |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, c in comparisons(spec, study, label):
        seeds = min(c.seeds)
        need = replicates_needed(c, delta, power=power, alpha=alpha)
        pairs = pairs_needed(c, delta, seeds, power, alpha)
        lines.append(f"| {name} | {c.seeds[0]}/{c.seeds[1]} | {c.pairs} | {c.difference:+.2f} | {c.seed ** 0.5:.2f} | "
                     f"{c.pair_cell ** 0.5:.2f} | {c.residual ** 0.5:.2f} | "
                     f"{detectable(c, seeds, power=power, alpha=alpha):.2f} | "
                     f"{need if need is not None else 'more pairs first'} | "
                     f"{pairs if pairs is not None else 'more seeds first'} |")
    lines += ["", "Var(D) = 2 sd_seed^2/S + 2 sd_cxp^2/P + 2 sd_res^2/(S P) (docs/metrics.md); seeds needed on the "
                  "pilot's pairs."]
    return "\n".join(lines)
