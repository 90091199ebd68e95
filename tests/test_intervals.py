"""Intervals over seeds and test pairs (hierarchical bootstrap) on synthetic per-pair data with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hykey_lit.metrics.intervals import hierarchical_bootstrap, paired_difference


def cells(rng: np.random.Generator, shift: float = 0.0, seed_sd: float = 0.02, seeds: int = 3,
          pairs: int = 100) -> tuple[np.ndarray, np.ndarray]:
    """Two cells tested on the same pairs: a shared pair effect, a per-seed offset, per-run noise."""
    pair = rng.normal(0.6, 0.2, pairs)
    a = pair + shift + rng.normal(0, seed_sd, (seeds, 1)) + rng.normal(0, 0.1, (seeds, pairs))
    b = pair + rng.normal(0, seed_sd, (seeds, 1)) + rng.normal(0, 0.1, (seeds, pairs))
    return a, b


def test_a_constant_metric_has_a_zero_width_interval_at_its_value() -> None:
    interval = hierarchical_bootstrap(np.full((3, 40), 0.7))
    assert interval.estimate == pytest.approx(0.7) and interval.half_width == pytest.approx(0.0, abs=1e-12)


def test_the_interval_of_a_mean_has_the_width_of_its_standard_error() -> None:
    rng = np.random.default_rng(0)
    values = rng.normal(0.5, 0.2, (1, 400))  # one seed: a plain bootstrap of the pairs
    interval = hierarchical_bootstrap(values, resamples=4000)
    assert interval.low < 0.5 < interval.high
    assert interval.half_width == pytest.approx(1.96 * 0.2 / np.sqrt(400), rel=0.15)


def test_a_true_difference_is_found_with_its_size() -> None:
    a, b = cells(np.random.default_rng(1), shift=0.1)
    interval = paired_difference(a, b)
    assert interval.excludes_zero() and interval.low < 0.1 < interval.high


def test_identical_cells_are_a_tie_in_at_least_95_percent_of_experiments() -> None:
    rng = np.random.default_rng(2)
    ties = sum(not paired_difference(*cells(rng), resamples=1000, seed=k).excludes_zero() for k in range(300))
    assert ties / 300 >= 0.93  # 0.95 nominal; 300 experiments leave about +-0.013 of Monte Carlo error


def test_pairing_is_what_resolves_a_small_difference() -> None:
    """The pair effect (sd 0.2) dwarfs a shift of 0.05: unpaired intervals overlap, the paired one excludes 0."""
    a, b = cells(np.random.default_rng(3), shift=0.05, seed_sd=0.0)
    ia, ib = hierarchical_bootstrap(a), hierarchical_bootstrap(b)
    assert ia.low < ib.high and ib.low < ia.high
    assert paired_difference(a, b).excludes_zero()


def test_cells_must_share_their_pairs() -> None:
    with pytest.raises(ValueError, match="same test pairs"):
        paired_difference(np.zeros((2, 10)), np.zeros((2, 11)))
