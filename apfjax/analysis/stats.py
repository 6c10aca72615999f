"""Statistics for comparing agents across seeds (pure numpy / scipy, no jax).

Conventions: per-run metric arrays are shaped (seeds, episodes); the episode axis
is always the last one. Every window is clipped to the episodes available, so a
20-episode smoke run goes through the same code as a 2000-episode run.
"""
from __future__ import annotations

import numpy as np
from scipy import stats as _sps

__all__ = [
    "check_finite",
    "moving_average",
    "seed_curves",
    "last_window_mean",
    "student_ttest",
    "welch_ttest",
    "iqm",
    "iqm_bootstrap_ci",
    "count_failures",
]


def check_finite(name: str, x) -> np.ndarray:
    """Return `x` as a float64 array; raise ValueError naming it if empty or non-finite."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite value(s) "
            f"(first at index {tuple(int(i) for i in np.argwhere(bad)[0])})"
        )
    return arr


def _check_window(window) -> int:
    if int(window) != window or window < 1:
        raise ValueError(f"window must be an integer >= 1, got {window!r}")
    return int(window)


def moving_average(x, window: int) -> np.ndarray:
    """Trailing mean over the last `window` episodes, current one included.

    x: (..., episodes). Returns the same shape: element i is the mean of
    x[..., max(0, i - window + 1): i + 1], so the first window-1 entries average
    the shorter prefix available rather than being dropped or zero-padded.
    """
    window = _check_window(window)
    arr = check_finite("x", x)
    n = arr.shape[-1]
    # Cumulative sums make this O(episodes) regardless of the window size.
    csum = np.cumsum(arr, axis=-1)
    csum = np.concatenate([np.zeros(arr.shape[:-1] + (1,)), csum], axis=-1)
    hi = np.arange(1, n + 1)
    lo = np.maximum(0, hi - window)
    return (csum[..., hi] - csum[..., lo]) / (hi - lo)


def seed_curves(env_return, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over seeds of each seed's moving-average curve.

    env_return: (seeds, episodes). Returns (mean, std), each (episodes,).
    std uses ddof=0 so a single seed gives a zero band instead of NaN.
    """
    arr = check_finite("env_return", env_return)
    if arr.ndim != 2:
        raise ValueError(f"env_return must be (seeds, episodes), got shape {arr.shape}")
    smooth = moving_average(arr, window)
    return smooth.mean(axis=0), smooth.std(axis=0)


def last_window_mean(x, window: int) -> np.ndarray:
    """Mean over the last `window` episodes (clipped to the episodes available).

    x: (..., episodes), e.g. (seeds, episodes). Returns x.shape[:-1], e.g. (seeds,).
    """
    window = _check_window(window)
    arr = check_finite("x", x)
    return arr[..., -min(window, arr.shape[-1]):].mean(axis=-1)


def _two_sample(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = check_finite("a", a).ravel()
    b = check_finite("b", b).ravel()
    if a.size < 2 or b.size < 2:
        raise ValueError(
            f"a t-test needs at least 2 values per sample, got {a.size} and {b.size}"
        )
    return a, b


def student_ttest(a, b) -> dict:
    """Student's two-sample t-test with pooled (equal) variance.

    a, b: 1-D samples, e.g. two agents' seed-averaged per-episode return curves,
    each (episodes,). Order matters for the sign: t < 0 when mean(a) < mean(b),
    so (DDPG, APF-DDPG) gives negative t when APF-DDPG is better, as in the paper.
    Returns {"t": float, "p": float} (two-sided p); both are NaN when the pooled
    variance is zero.
    """
    a, b = _two_sample(a, b)
    res = _sps.ttest_ind(a, b, equal_var=True)
    return {"t": float(res.statistic), "p": float(res.pvalue)}


def welch_ttest(a, b) -> dict:
    """Welch's unequal-variance t-test, e.g. on per-seed last-window means.

    a, b: 1-D samples, each (seeds,) with at least 2 entries.
    Returns {"t": float, "p": float} (two-sided p).
    """
    a, b = _two_sample(a, b)
    res = _sps.ttest_ind(a, b, equal_var=False)
    return {"t": float(res.statistic), "p": float(res.pvalue)}


def iqm(x) -> float:
    """Interquartile mean: mean of the middle 50% (25% trimmed from each end).

    x: any shape, flattened (e.g. per-seed scores, (seeds,)). Same definition as
    rliable: scipy.stats.trim_mean(x, 0.25).
    """
    arr = check_finite("x", x).ravel()
    return float(_sps.trim_mean(arr, 0.25))


def iqm_bootstrap_ci(
    x, samples: int = 2000, ci: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """IQM with a percentile-bootstrap confidence interval over seeds.

    x: (seeds,) per-seed scores. Seeds are resampled with replacement `samples`
    times from numpy.random.default_rng(seed), so equal arguments give equal output.
    Returns (iqm, lo, hi) where [lo, hi] is the central `ci` interval of the
    bootstrap IQMs.
    """
    arr = check_finite("x", x).ravel()
    if int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    if not 0.0 < ci < 1.0:
        raise ValueError(f"ci must lie in (0, 1), got {ci!r}")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, arr.size, size=(int(samples), arr.size))
    boot = _sps.trim_mean(arr[idx], 0.25, axis=1)
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return iqm(arr), float(lo), float(hi)


def count_failures(last_means, threshold: float) -> tuple[int, list[int]]:
    """Seeds whose last-window mean environment return is strictly below `threshold`.

    last_means: (seeds,). Returns (count, sorted list of failing seed indices).
    A seed exactly at the threshold is not a failure.
    """
    arr = check_finite("last_means", last_means).ravel()
    idx = [int(i) for i in np.flatnonzero(arr < threshold)]
    return len(idx), idx
