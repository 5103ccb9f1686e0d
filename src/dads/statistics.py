"""Statistics over training seeds: mean, interquartile mean and a 95% bootstrap confidence
interval (``scipy.stats``), as ``dads reproduce`` and ``dads sweep --report`` write them (with no
interval below ``MIN_CI_SEEDS`` seeds)."""

from __future__ import annotations

import numpy as np

MIN_CI_SEEDS = 3
"""Fewest seeds over which ``dads reproduce`` and ``dads sweep --report`` show a confidence
interval: a bootstrap over 1 seed is the point itself and over 2 seeds their min-max, not a 95%
interval."""


def mean_ci(values: np.ndarray, min_seeds: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over axis 0 (seeds) and its 95% bootstrap confidence interval (percentile, 2,000
    resamples, seeded). One seed: the interval is the mean itself. Fewer than ``min_seeds``
    seeds (e.g. ``MIN_CI_SEEDS``): no interval, NaN bounds (JSON null, no band in a figure)."""
    from scipy.stats import bootstrap

    v = np.asarray(values, float)
    mean = v.mean(0)
    if len(v) < min_seeds:
        return mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)
    if len(v) < 2:
        return mean, mean.copy(), mean.copy()
    res = bootstrap((v,), np.mean, axis=0, confidence_level=0.95, n_resamples=2000, method="percentile",
                    random_state=np.random.default_rng(0), vectorized=True)  # fmt: skip
    lo, hi = res.confidence_interval
    same = np.all(v == v[:1], axis=0)  # every seed equal: a degenerate, zero-width interval
    return mean, np.where(same, mean, lo), np.where(same, mean, hi)


def iqm(values: np.ndarray) -> np.ndarray:
    """Interquartile mean over axis 0 (seeds): the mean of the middle 50% (``trim_mean`` cutting
    25% at each end, rliable's IQM). Fewer than 4 seeds cut nothing: the mean."""
    from scipy.stats import trim_mean

    return np.asarray(trim_mean(np.asarray(values, float), 0.25, axis=0))


def iqm_ci(values: np.ndarray, min_seeds: int = MIN_CI_SEEDS) -> tuple[float, float, float]:
    """The interquartile mean over seeds (``iqm``) and its 95% bootstrap interval (percentile,
    2,000 resamples of the seeds, seeded): with one task, rliable's stratified bootstrap of the
    IQM is this bootstrap over training seeds. Fewer than ``min_seeds`` seeds: NaN bounds."""
    from scipy.stats import bootstrap

    v = np.asarray(values, float).ravel()
    point = float(iqm(v))
    if len(v) < min_seeds:
        return point, float("nan"), float("nan")
    if np.all(v == v[0]):
        return point, point, point
    def statistic(x, axis):
        return iqm(np.moveaxis(x, axis, 0))

    res = bootstrap((v,), statistic, confidence_level=0.95, n_resamples=2000, method="percentile",
                    random_state=np.random.default_rng(0), vectorized=True)  # fmt: skip
    lo, hi = res.confidence_interval
    return point, float(lo), float(hi)


__all__ = ["MIN_CI_SEEDS", "iqm", "iqm_ci", "mean_ci"]
