"""``sweep plan``: variance components recovered from simulated studies with known components, and replicates
that detect the planted difference about 80% of the time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hykey_lit.sweep.power import Components, detectable, pairs_needed, replicates_needed, variance_components


def _study(rng: np.random.Generator, seeds: int, pairs: int, sd_seed: float, sd_cp: float, sd_res: float,
           delta: float, pair_effect: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(seeds, pairs) per-pair values of two cells on shared pairs: B = pair + noise, A = B's model + delta."""
    pair = rng.normal(50, 10, pairs) if pair_effect is None else pair_effect

    def cell(shift: float) -> np.ndarray:
        return (shift + pair[None] + rng.normal(0, sd_cp, pairs)[None] + rng.normal(0, sd_seed, (seeds, 1))
                + rng.normal(0, sd_res, (seeds, pairs)))

    return cell(delta), cell(0.0)


def test_the_components_of_a_simulated_study_are_recovered() -> None:
    rng = np.random.default_rng(0)
    estimates = [variance_components(*_study(rng, 12, 500, 2.0, 4.0, 15.0, 1.0)) for _ in range(20)]
    # the mean of the estimates over 20 studies is within 15% of the planted variances
    assert np.mean([e.seed for e in estimates]) == pytest.approx(4.0, rel=0.15)
    assert np.mean([e.pair_cell for e in estimates]) == pytest.approx(16.0, rel=0.15)
    assert np.mean([e.residual for e in estimates]) == pytest.approx(225.0, rel=0.02)
    assert np.mean([e.difference for e in estimates]) == pytest.approx(1.0, abs=0.3)


def test_the_planned_replicates_detect_the_planted_difference_about_80_percent_of_the_time() -> None:
    truth = Components(seed=9.0, pair_cell=16.0, residual=400.0, seeds=(3, 3), pairs=600, difference=0.0)
    delta = 3.0
    seeds = replicates_needed(truth, delta)
    assert seeds is not None and detectable(truth, seeds) <= delta < detectable(truth, seeds - 1)
    rng = np.random.default_rng(1)
    pair = rng.normal(50, 10, truth.pairs)
    detected = 0
    runs = 400
    for _ in range(runs):
        a, b = _study(rng, seeds, truth.pairs, 3.0, 4.0, 20.0, delta, pair)
        difference = a.mean() - b.mean()
        detected += abs(difference) / truth.standard_error(seeds) > 1.959964
    # the planner asks for the smallest S with power >= 80%: the rate lies between 80% and S - 1's power
    floor = 0.8 - 0.06
    assert floor < detected / runs < 0.95, (seeds, detected / runs)


def test_pairs_or_seeds_first_when_one_term_alone_is_too_large() -> None:
    pairs_bound = Components(seed=0.0, pair_cell=400.0, residual=0.0, seeds=(3, 3), pairs=100, difference=0.0)
    assert replicates_needed(pairs_bound, 3.0) is None  # the pairs' own term is above 3 points at 100 pairs
    assert pairs_needed(pairs_bound, 3.0, seeds=3) == int(np.ceil(800 / (3.0 / 2.8016) ** 2))
    seed_bound = Components(seed=100.0, pair_cell=0.0, residual=0.0, seeds=(3, 3), pairs=100, difference=0.0)
    assert pairs_needed(seed_bound, 3.0, seeds=3) is None
    assert replicates_needed(seed_bound, 3.0) == int(np.ceil(200 / (3.0 / 2.8016) ** 2))


@pytest.mark.slow
def test_sweep_plan_prints_the_replicates_of_each_comparison(tmp_path: Path, tiny_data: dict,
                                                             capsys: pytest.CaptureFixture) -> None:
    from hykey_lit.commands.sweep import main as sweep_main
    from test_sweep import per_pair_study

    spec, _ = per_pair_study(tmp_path, tiny_data, {"A": 0.0, "B": 0.02}, replicates=3, pairs=200, seed_sd=0.01)
    path = spec.path
    assert sweep_main(["plan", str(path), "--detect", "1", "--metric", "MMA AUC"]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("| B |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1] == "3/3" and cells[2] == "200" and abs(float(cells[3]) - 2.0) < 1.0  # +2 points planted
    assert int(cells[8]) >= 2
    from hykey_lit.sweep.spec import SweepSpecError

    with pytest.raises(SweepSpecError, match="--metric 'nope': not a report metric of grid.yaml"):
        sweep_main(["plan", str(path), "--detect", "1", "--metric", "nope"])
