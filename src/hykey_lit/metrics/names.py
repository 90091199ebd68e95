"""The one registry of metric names: the key every run and ``evaluate`` logs, the label tables show, the scale
from the files' fractions to the tables' percent. ``evaluate``'s columns, the sweeps' report catalogue and the
set of keys a run logs all come from here."""

from __future__ import annotations

from dataclasses import dataclass

from .planar import CORNER_THRESHOLDS, LOC_PX, THRESHOLDS
from .pose import POSE_THRESHOLDS


@dataclass(frozen=True)
class MetricName:
    key: str  # as logged, without the stage: ``planar/rep_auc``, ``pose/maa@10``
    label: str  # as tables show it: ``Rep AUC``, ``mAA@10``
    scale: float = 100.0  # every rate is a fraction in the files, percent in the tables; 1 for pixels
    higher_is_better: bool = True  # the tables' ranks (an error in px ranks the lowest first)

    def logged(self, stage: str = "test") -> str:
        """The key a run logs in ``stage`` (``test/pose/maa@10``)."""
        return f"{stage}/{self.key}"


def _t(value: float) -> str:
    return f"{value:g}"


PLANAR_AUCS = tuple(MetricName(f"planar/{k}_auc", f"{name} AUC") for k, name in
                    (("rep", "Rep"), ("ms", "MS"), ("mma", "MMA"), ("mha", "MHA")))
CORNER_AUCS = tuple(MetricName(f"planar/h_auc@{_t(t)}", f"H AUC@{_t(t)}px") for t in CORNER_THRESHOLDS)
POSE_MAA = tuple(MetricName(f"pose/maa@{_t(t)}", f"mAA@{_t(t)}") for t in POSE_THRESHOLDS)
# the two pose AUCs say which they are: the literature's (SuperGlue, LightGlue, glue-factory) and the reference
# code's 1-degree trapezoid (docs/metrics.md)
POSE_AUCS = (*(MetricName(f"pose/auc_exact@{_t(t)}", f"pose AUC@{_t(t)} (literature)") for t in POSE_THRESHOLDS),
             *(MetricName(f"pose/auc_1deg@{_t(t)}", f"pose AUC@{_t(t)} (reference, 1 deg)") for t in POSE_THRESHOLDS))

# the reprojection error (px) of the correct matches, mean over pairs of each pair's mean (metrics/planar.py)
LOCALISATION = MetricName(f"planar/loc@{_t(LOC_PX)}", f"Loc@{_t(LOC_PX)} px", scale=1.0, higher_is_better=False)

# the paper's Tables 2 and 3
HEADLINE = (*PLANAR_AUCS, *POSE_MAA)
# the columns of ``evaluate --compare``: the paper's, then the localisation
COMPARE = (*HEADLINE, LOCALISATION)
# a sweep report's columns where its file names none: Rep AUC, MS AUC, mAA@10
REPORT_DEFAULT = (PLANAR_AUCS[0], PLANAR_AUCS[1], POSE_MAA[1])
# what a sweep file's ``report.metrics`` may name by label
CATALOGUE = {m.label: m for m in (*PLANAR_AUCS, *CORNER_AUCS, *POSE_MAA, *POSE_AUCS, LOCALISATION)}


def logged_metrics(stage: str = "test") -> set[str]:
    """Every key a run logs in ``stage`` (the planar and pose metric classes' keys and the score)."""
    planar = {f"{k}@{_t(t)}" for k in ("rep", "ms", "mma", "mha") for t in THRESHOLDS}
    planar |= {f"{k}_auc" for k in ("rep", "ms", "mma", "mha")} | {f"h_auc@{_t(t)}" for t in CORNER_THRESHOLDS}
    planar |= {f"{k}@{_t(LOC_PX)}" for k in ("loc", "loc_dx", "loc_dy", "loc_median", "loc_p90")}
    planar |= {"pairs", "matches_per_pair"}
    pose = {f"{k}@{_t(t)}" for k in ("maa", "auc_exact", "auc_1deg") for t in POSE_THRESHOLDS} | {"pairs", "failures"}
    return {f"{stage}/planar/{k}" for k in planar} | {f"{stage}/pose/{k}" for k in pose} | {f"{stage}/score"}
