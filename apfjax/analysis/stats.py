"""Statistics for comparing agents across seeds (pure numpy / scipy, no jax).

Conventions: per-run metric arrays are shaped (seeds, episodes); the episode axis
is always the last one. Every window is clipped to the episodes available, so a
20-episode smoke run goes through the same code as a 2000-episode run.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy import special as _special
from scipy import stats as _sps

__all__ = [
    "check_finite",
    "moving_average",
    "seed_curves",
    "last_window_mean",
    "student_ttest",
    "paired_ttest",
    "iqm",
    "iqm_bootstrap_ci",
    "mean_bootstrap_ci",
    "count_failures",
    "paired_outcomes",
    "mcnemar_exact",
    "fisher_failures",
    "boschloo_failures",
    "rate_difference_ci",
    "wilson_interval",
    "first_reach",
    "failure_anatomy",
    "log_rank",
    "kaplan_meier",
    "kaplan_meier_median",
    "fisher_pvalues_equal_n",
    "fisher_exact_power",
    "seeds_for_power_fisher",
    "mcnemar_exact_power",
    "seeds_for_power_mcnemar",
    "holm",
    "learning_curve_auc",
    "paired_bootstrap_ci",
    "autocorrelation",
    "effective_sample_size",
    "seeds_for_power_proportions",
    "ttest_power",
    "seeds_for_power_ttest",
    "cohens_d",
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


def paired_ttest(a, b) -> dict:
    """The paired t-test (two-sided) of per-seed values, b[i] paired with a[i].

    a, b: (seeds,) with at least 2 pairs, e.g. two agents' per-seed AUCs when seed i
    of both starts from the same key. The one-sample t-test of the differences b - a
    (scipy.stats.ttest_rel(b, a)): t > 0 when b is higher. Returns {"t", "p", "df"};
    t and p are NaN when every difference is the same.
    """
    a, b = _two_sample(a, b)
    if a.size != b.size:
        raise ValueError(f"paired samples must have equal sizes, got {a.size} and {b.size}")
    d = b - a
    if (d == d[0]).all():  # no spread: the t statistic has no finite value
        return {"t": float("nan"), "p": float("nan"), "df": int(a.size - 1)}
    res = _sps.ttest_rel(b, a)
    return {"t": float(res.statistic), "p": float(res.pvalue), "df": int(a.size - 1)}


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
    _check_ci(ci)
    idx = _bootstrap_indices(arr.size, samples, seed)
    boot = _sps.trim_mean(arr[idx], 0.25, axis=1)
    lo, hi = _percentile_interval(boot, ci)
    return iqm(arr), lo, hi


def mean_bootstrap_ci(
    x, samples: int = 2000, ci: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """Mean with a percentile-bootstrap confidence interval over seeds.

    x: (seeds,) per-seed scores. The same resampling as iqm_bootstrap_ci (the same
    draws for the same seed and size). Returns (mean, lo, hi).
    """
    arr = check_finite("x", x).ravel()
    _check_ci(ci)
    boot = arr[_bootstrap_indices(arr.size, samples, seed)].mean(axis=1)
    lo, hi = _percentile_interval(boot, ci)
    return float(arr.mean()), lo, hi


def _check_ci(ci) -> None:
    if not 0.0 < ci <= 1.0:
        raise ValueError(f"ci must lie in (0, 1], got {ci!r}")


def _bootstrap_indices(n: int, samples, seed: int) -> np.ndarray:
    """(samples, n) seed indices drawn with replacement from default_rng(seed)."""
    if int(samples) != samples or samples < 1:
        raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
    return np.random.default_rng(seed).integers(0, n, size=(int(samples), n))


def _percentile_interval(boot: np.ndarray, ci: float) -> tuple[float, float]:
    alpha = (1.0 - ci) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return float(lo), float(hi)


def count_failures(last_means, threshold: float) -> tuple[int, list[int]]:
    """Seeds whose last-window mean environment return is strictly below `threshold`.

    last_means: (seeds,). Returns (count, sorted list of failing seed indices).
    A seed exactly at the threshold is not a failure.
    """
    arr = check_finite("last_means", last_means).ravel()
    idx = [int(i) for i in np.flatnonzero(arr < threshold)]
    return len(idx), idx


def paired_outcomes(ids_a, failed_a, ids_b, failed_b) -> dict:
    """Two arms' failures paired by seed id: the four cells of the paired 2x2 table.

    ids_a, ids_b: each arm's seed ids (its seed axis, any order); failed_a, failed_b:
    the seed ids among them that failed. Seed s of one arm is paired with seed s of the
    other, never with another position, so pooled parts in any order pair alike.
    Returns {"a_only", "b_only", "both", "neither"}: a_only counts the seeds where the
    first arm failed and the second did not. Raises ValueError (one line) when an arm
    repeats a seed id, when the arms' seed ids differ, or when a failed id is not one
    of its arm's.
    """
    sets = []
    for name, ids, failed in (("first", ids_a, failed_a), ("second", ids_b, failed_b)):
        ids, failed = [int(i) for i in ids], {int(i) for i in failed}
        if len(set(ids)) != len(ids):
            raise ValueError(f"the {name} arm repeats a seed id; allowed: each seed id once per arm")
        if not failed <= set(ids):
            raise ValueError(f"the {name} arm's failed seed ids {sorted(failed - set(ids))} are not among its "
                             "seed ids")
        sets.append((set(ids), failed))
    (all_a, fail_a), (all_b, fail_b) = sets
    if all_a != all_b:
        raise ValueError(f"can't pair the arms by seed: seed ids only in the first {_ids_text(all_a - all_b)}, "
                         f"only in the second {_ids_text(all_b - all_a)}; allowed: arms with the same seed ids")
    return {"a_only": len(fail_a - fail_b), "b_only": len(fail_b - fail_a), "both": len(fail_a & fail_b),
            "neither": len(all_a - fail_a - fail_b)}


def _ids_text(ids: set) -> str:
    ids = sorted(ids)
    return "none" if not ids else ", ".join(map(str, ids[:5])) + (f" … ({len(ids)})" if len(ids) > 5 else "")


def _mcnemar_p(k, m) -> np.ndarray:
    """Two-sided exact McNemar p of k of m discordant pairs falling one way (arrays
    broadcast): under H0 k ~ Binom(m, 1/2), a symmetric law, so the outcomes at most
    as likely as k are the two tails beyond min(k, m - k): p = min(1, 2 P(K <= min(k, m - k)))."""
    k, m = np.asarray(k), np.asarray(m)
    return np.minimum(1.0, 2.0 * _sps.binom.cdf(np.minimum(k, m - k), m, 0.5))


def mcnemar_exact(a_only: int, b_only: int, both: int = 0, neither: int = 0) -> dict:
    """The exact McNemar test (two-sided) of paired failures.

    Only the discordant pairs carry information on a difference: a_only (the first arm
    failed, the second did not) and b_only. Under equal failure rates a_only is
    Binom(a_only + b_only, 1/2); p is the two-sided exact binomial p-value, 1 without
    discordant pairs. ``both`` and ``neither`` (the concordant cells) are returned, not
    used. Returns {"p", "a_only", "b_only", "both", "neither"}.
    """
    for name, v in (("a_only", a_only), ("b_only", b_only), ("both", both), ("neither", neither)):
        if int(v) != v or v < 0:
            raise ValueError(f"{name} must be a count >= 0, got {v!r}")
    m = int(a_only) + int(b_only)
    p = 1.0 if m == 0 else float(_mcnemar_p(int(a_only), m))
    return {"p": p, "a_only": int(a_only), "b_only": int(b_only), "both": int(both), "neither": int(neither)}


def fisher_failures(failed_a: int, n_a: int, failed_b: int, n_b: int) -> dict:
    """Fisher's exact test (two-sided) that two agents fail equally often.

    The 2x2 table is [[failed_a, n_a - failed_a], [failed_b, n_b - failed_b]] (rows:
    agents, columns: failed / not failed seeds). Returns {"odds_ratio", "p", "table"};
    the odds ratio is scipy's sample odds ratio (failed_a·ok_b)/(ok_a·failed_b), inf
    or NaN when a cell is zero.
    """
    _check_counts(failed_a, n_a, failed_b, n_b)
    table = [[int(failed_a), int(n_a - failed_a)], [int(failed_b), int(n_b - failed_b)]]
    res = _sps.fisher_exact(table, alternative="two-sided")
    return {"odds_ratio": float(res.statistic), "p": float(res.pvalue), "table": table}


def _check_counts(failed_a, n_a, failed_b, n_b) -> None:
    for name, v in (("failed_a", failed_a), ("n_a", n_a), ("failed_b", failed_b), ("n_b", n_b)):
        if int(v) != v or v < 0:
            raise ValueError(f"{name} must be a count >= 0, got {v!r}")
    if failed_a > n_a or failed_b > n_b:
        raise ValueError("failures cannot exceed the number of seeds")


def boschloo_failures(failed_a: int, n_a: int, failed_b: int, n_b: int,
                      sampling_points: int = 32) -> dict:
    """Boschloo's exact test (two-sided) that two agents fail equally often.

    Each agent's failures are a binomial draw from its n seeds; the test's statistic
    is Fisher's one-sided p-value, and its p-value the largest probability, over the
    common failure rate, of a statistic at least as extreme. scipy.stats.boschloo_exact
    computes it (its two-sided p is twice the smaller one-sided p, at most 1); scipy
    takes the binomial samples as the table's columns, so it gets the transpose of
    ``table``. ``sampling_points`` sets the resolution of scipy's search over the
    common rate. Returns {"p", "statistic", "table"} with ``table`` as in
    fisher_failures (rows: agents).
    """
    _check_counts(failed_a, n_a, failed_b, n_b)
    table = [[int(failed_a), int(n_a - failed_a)], [int(failed_b), int(n_b - failed_b)]]
    res = _sps.boschloo_exact(np.array(table).T, alternative="two-sided", n=sampling_points)
    return {"p": float(res.pvalue), "statistic": float(res.statistic), "table": table}


def rate_difference_ci(failed_a: int, n_a: int, failed_b: int, n_b: int,
                       ci: float = 0.95) -> tuple[float, float, float]:
    """Difference of failure rates b - a with Newcombe's hybrid score interval.

    Newcombe (1998, Statistics in Medicine 17:873, method 10) combines each rate's
    Wilson score interval [l, u] (scipy.stats.binomtest(...).proportion_ci):
    lo = d - sqrt((p_b - l_b)² + (u_a - p_a)²), hi = d + sqrt((u_b - p_b)² + (p_a - l_a)²),
    d = p_b - p_a. It keeps its coverage at 20 seeds and at rates of 0 or 1, where
    the normal (Wald) interval does not. Returns (d, lo, hi).
    """
    _check_counts(failed_a, n_a, failed_b, n_b)
    _check_ci(ci)
    if n_a < 1 or n_b < 1:
        raise ValueError("each agent needs at least one seed")

    pa, la, ua = wilson_interval(failed_a, n_a, ci)
    pb, lb, ub = wilson_interval(failed_b, n_b, ci)
    d = pb - pa
    return (float(d), float(d - math.hypot(pb - lb, ua - pa)),
            float(d + math.hypot(ub - pb, pa - la)))


def wilson_interval(k: int, n: int, ci: float = 0.95) -> tuple[float, float, float]:
    """Rate k / n with its Wilson score interval (scipy.stats.binomtest(k, n)
    .proportion_ci(ci, method="wilson")), which keeps its coverage for small n and
    rates of 0 or 1. Returns (rate, lo, hi)."""
    _check_ci(ci)
    if int(n) != n or n < 1 or int(k) != k or not 0 <= k <= n:
        raise ValueError(f"need counts 0 <= k <= n with n >= 1, got k={k!r}, n={n!r}")
    interval = _sps.binomtest(int(k), int(n)).proportion_ci(ci, method="wilson")
    return float(k / n), float(interval.low), float(interval.high)


def first_reach(x, window: int, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """When each seed's trailing mean first reaches `threshold`.

    x: (seeds, episodes), e.g. per-episode success (0/1). The trailing mean at episode
    t (1-based) averages episodes t - window + 1 .. t and counts only once a full
    window exists (t >= window), so one lucky early success is not a 100% rate; the
    window is clipped to the episodes available. Returns (episodes, reached), each
    (seeds,): the first t whose full-window mean is >= threshold, or the run's
    episode count where it never is (reached False: right-censored there).
    """
    arr = check_finite("x", x)
    if arr.ndim != 2:
        raise ValueError(f"x must be (seeds, episodes), got shape {arr.shape}")
    w = min(_check_window(window), arr.shape[-1])
    full = moving_average(arr, w)[:, w - 1:] >= threshold  # (seeds, episodes - w + 1)
    reached = full.any(axis=1)
    episodes = np.where(reached, full.argmax(axis=1) + w, arr.shape[-1])
    return episodes.astype(np.int64), reached


def failure_anatomy(x, threshold: float, last_window: int,
                    smooth_window: int) -> dict[str, list[int]]:
    """Seeds that fail, split into those that never learned and those that collapsed.

    x: (seeds, episodes), e.g. per-episode success. A seed fails when its mean over the
    last `last_window` episodes is strictly below `threshold` (count_failures); it
    never learned when, in addition, no full `smooth_window` trailing mean ever
    reached the threshold (first_reach), and collapsed when one did. Returns
    {"failed", "never_learned", "collapsed"}: sorted seed indices, the last two
    partitioning the first.
    """
    arr = check_finite("x", x)
    _, failed = count_failures(last_window_mean(arr, last_window), threshold)
    _, reached = first_reach(arr, smooth_window, threshold)
    return {"failed": failed,
            "never_learned": [i for i in failed if not reached[i]],
            "collapsed": [i for i in failed if reached[i]]}


def _censored(name: str, episodes, reached):
    t = check_finite(name, episodes).ravel()
    r = np.asarray(reached, dtype=bool).ravel()
    if t.shape != r.shape:
        raise ValueError(f"{name}: {t.size} times but {r.size} event flags")
    return _sps.CensoredData.right_censored(t, ~r), int(r.sum())


def log_rank(episodes_a, reached_a, episodes_b, reached_b) -> dict:
    """Log-rank test (two-sided) that two agents reach the threshold equally fast.

    episodes_*, reached_*: (seeds,) from first_reach (reached False = right-censored).
    scipy.stats.logrank; its statistic z is signed: z < 0 when agent a has fewer
    events than expected under equal curves, i.e. agent b reaches it sooner.
    Returns {"statistic": z, "chi2": z², "p"}; all None when neither agent has an event.
    """
    xa, ea = _censored("episodes_a", episodes_a, reached_a)
    xb, eb = _censored("episodes_b", episodes_b, reached_b)
    if ea + eb == 0:
        return {"statistic": None, "chi2": None, "p": None}
    res = _sps.logrank(xa, xb, alternative="two-sided")
    z = float(res.statistic)
    return {"statistic": z, "chi2": z * z, "p": float(res.pvalue)}


def kaplan_meier(episodes, reached) -> tuple[np.ndarray, np.ndarray]:
    """Kaplan–Meier estimate of the fraction of seeds still short of the threshold.

    episodes, reached: (seeds,) from first_reach. scipy.stats.ecdf on the right-censored
    data. Returns (t, s): the distinct observed times (k,) and the survival function
    just after each (k,), a step function that is 1 before t[0].
    """
    data, _ = _censored("episodes", episodes, reached)
    sf = _sps.ecdf(data).sf
    return np.asarray(sf.quantiles, dtype=np.float64), np.asarray(sf.probabilities, dtype=np.float64)


def kaplan_meier_median(episodes, reached) -> float | None:
    """The Kaplan–Meier median time: the first t at which the estimated fraction still
    short of the threshold is <= 0.5; None when it stays above (not reached)."""
    t, s = kaplan_meier(episodes, reached)
    below = np.flatnonzero(s <= 0.5 + 1e-12)
    return float(t[below[0]]) if below.size else None


def _log_comb(n, k):
    return _special.gammaln(n + 1) - _special.gammaln(k + 1) - _special.gammaln(n - k + 1)


@functools.lru_cache(maxsize=512)
def fisher_pvalues_equal_n(n: int) -> np.ndarray:
    """Two-sided Fisher exact p-values of every table with n seeds per agent.

    Returns an (n+1, n+1) array, read-only: entry [x_a, x_b] is scipy.stats.fisher_exact's
    p for [[x_a, n - x_a], [x_b, n - x_b]]. Given the total k = x_a + x_b, x_a follows
    the hypergeometric law; its p is the total probability of the x at most as likely
    (within a relative 1e-7, as scipy). All tables of one k are done at once: the
    log-probabilities of column k are shifted by k times a span larger than their
    range, so one searchsorted over the flattened columns serves every k.
    """
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    n = int(n)
    x = np.arange(n + 1)[:, None]                     # x_a
    k = np.arange(2 * n + 1)[None, :]                 # x_a + x_b
    valid = (x <= k) & (k - x <= n)
    logp = np.where(valid, _log_comb(n, x) + _log_comb(n, np.clip(k - x, 0, n))
                    - _log_comb(2 * n, k), -np.inf)   # (n+1, 2n+1)
    order = np.sort(logp, axis=0)
    cum = np.vstack([np.zeros((1, 2 * n + 1)), np.cumsum(np.exp(order), axis=0)])
    span = 4.0 * (n * math.log(4.0) + 10.0)           # log C(2n, n) <= n log 4
    def key(v):
        return np.maximum(v, -span / 2) + k * span
    flat = key(order).T.ravel()
    pos = np.searchsorted(flat, key(logp + 1e-7).T.ravel(), side="right")
    pos = pos.reshape(2 * n + 1, n + 1).T - k * (n + 1)  # entries <= each, per column
    p_given_k = np.take_along_axis(cum, pos, axis=0)  # (n+1, 2n+1)
    xb = np.arange(n + 1)[None, :]
    out = np.minimum(p_given_k[x, x + xb], 1.0)
    out.setflags(write=False)
    return out


def fisher_exact_power(p_a: float, p_b: float, n: int, alpha: float = 0.05) -> float:
    """Power of the two-sided Fisher exact test at level alpha, n seeds per agent.

    Exact: the sum over every (x_a, x_b) of Binom(x_a; n, p_a)·Binom(x_b; n, p_b) where
    Fisher's p (fisher_pvalues_equal_n) is <= alpha.
    """
    for name, p in (("p_a", p_a), ("p_b", p_b)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {p!r}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    reject = fisher_pvalues_equal_n(n) <= alpha
    x = np.arange(n + 1)
    return float(_sps.binom.pmf(x, n, p_a) @ reject @ _sps.binom.pmf(x, n, p_b))


def seeds_for_power_fisher(p_a: float, p_b: float, alpha: float = 0.05, power: float = 0.8,
                           n_max: int = 200) -> int | None:
    """Smallest seeds per agent n at which fisher_exact_power reaches `power`.

    The exact power saw-tooths in n (the test's discreteness), so every n from 2 up
    is tried, not a bisection. None when p_a == p_b or no n <= n_max suffices.
    """
    return _smallest_n(fisher_exact_power, p_a, p_b, alpha, power, n_max)


def _smallest_n(power_at, p_a: float, p_b: float, alpha: float, power: float, n_max: int) -> int | None:
    """The smallest n in 2 .. n_max with power_at(p_a, p_b, n, alpha) >= power, trying
    every n (exact power saw-tooths in n); None when p_a == p_b or none suffices."""
    _check_power(alpha, power)
    if p_a == p_b:
        return None
    for n in range(2, int(n_max) + 1):
        if power_at(p_a, p_b, n, alpha) >= power:
            return n
    return None


def mcnemar_exact_power(p_a: float, p_b: float, n: int, alpha: float = 0.05) -> float:
    """Power of the two-sided exact McNemar test at level alpha over n seed pairs, when
    the arms fail independently with rates p_a and p_b.

    Exact: a pair is discordant a-only with q_a = p_a (1 - p_b) and b-only with
    q_b = (1 - p_a) p_b; the m discordant pairs are Binom(n, q_a + q_b) and, given m,
    the a-only ones Binom(m, q_a / (q_a + q_b)). The power sums these probabilities over
    the (m, k) the test rejects (its p <= alpha). Common random numbers correlate the
    arms' outcomes positively, which leaves fewer discordant pairs for the same rates
    and raises the power, so this is a lower bound for the paired design.
    """
    for name, p in (("p_a", p_a), ("p_b", p_b)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {p!r}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    n = int(n)
    q_a, q_b = p_a * (1.0 - p_b), (1.0 - p_a) * p_b
    q = q_a + q_b
    if q == 0.0:
        return 0.0  # no pair is ever discordant: the test never rejects
    m = np.arange(n + 1)[:, None]
    k = np.arange(n + 1)[None, :]
    valid = k <= m
    reject = valid & (_mcnemar_p(np.minimum(k, m), m) <= alpha)
    weight = _sps.binom.pmf(m, n, q) * np.where(valid, _sps.binom.pmf(np.minimum(k, m), m, q_a / q), 0.0)
    return float(np.sum(weight * reject))


def seeds_for_power_mcnemar(p_a: float, p_b: float, alpha: float = 0.05, power: float = 0.8,
                            n_max: int = 200) -> int | None:
    """Smallest seed pairs n at which mcnemar_exact_power reaches `power`; every n from
    2 up is tried (the exact power saw-tooths in n). None when p_a == p_b or no
    n <= n_max suffices."""
    return _smallest_n(mcnemar_exact_power, p_a, p_b, alpha, power, n_max)


def holm(pvalues, alpha: float = 0.05) -> dict:
    """Holm's step-down correction of m hypotheses at family-wise level alpha.

    pvalues: (m,). The smallest p is tested at alpha / m, the next at alpha / (m - 1)
    only if the first was rejected, and so on: testing stops at the first p above its
    level. Returns, each in the order given, {"levels": the level each p is tested at
    (by its rank), "adjusted": Holm's adjusted p-values (max over the smaller ranks of
    min(1, (m - rank) p)), "reject": bool}. A hypothesis is rejected exactly when its
    adjusted p is <= alpha.
    """
    p = check_finite("pvalues", pvalues).ravel()
    if ((p < 0) | (p > 1)).any():
        raise ValueError("p-values must lie in [0, 1]")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    m = p.size
    order = np.argsort(p, kind="stable")
    level = alpha / (m - np.arange(m))
    passed = np.cumprod(p[order] <= level).astype(bool)  # step-down: stop at the first failure
    adjusted = np.maximum.accumulate(np.minimum(1.0, (m - np.arange(m)) * p[order]))
    out = {"levels": np.empty(m), "adjusted": np.empty(m), "reject": np.empty(m, bool)}
    out["levels"][order], out["adjusted"][order], out["reject"][order] = level, adjusted, passed
    return {k: v.tolist() for k, v in out.items()}


def learning_curve_auc(x, episodes: int | None = None) -> tuple[np.ndarray, int]:
    """Area under each seed's learning curve, as a mean return per episode.

    x: (..., episodes) per-episode returns, e.g. (seeds, episodes). Averages the first
    min(episodes, available) episodes (all of them when `episodes` is None).
    Returns (x.shape[:-1] array, number of episodes used).
    """
    arr = check_finite("x", x)
    n = arr.shape[-1] if episodes is None else min(_check_window(episodes), arr.shape[-1])
    return arr[..., :n].mean(axis=-1), n


def paired_bootstrap_ci(a, b, samples: int = 2000, ci: float = 0.95,
                        seed: int = 0) -> tuple[float, float, float]:
    """Mean paired difference mean(b - a) with a percentile-bootstrap interval.

    a, b: (seeds,) per-seed scores, b[i] paired with a[i]. The seed indices are
    resampled with replacement `samples` times from numpy.random.default_rng(seed)
    (the same draws as iqm_bootstrap_ci for the same seed and size), each draw
    taking both members of a pair. Returns (difference, lo, hi).
    """
    a = check_finite("a", a).ravel()
    b = check_finite("b", b).ravel()
    if a.size != b.size:
        raise ValueError(f"paired samples must have equal sizes, got {a.size} and {b.size}")
    _check_ci(ci)
    d = b - a
    boot = d[_bootstrap_indices(d.size, samples, seed)].mean(axis=1)
    lo, hi = _percentile_interval(boot, ci)
    return float(d.mean()), lo, hi


def autocorrelation(x) -> np.ndarray:
    """Sample autocorrelation ρ_k, k = 0..n-1, of a 1-D series (n,).

    The usual biased estimator: ρ_k = c_k / c_0 with
    c_k = (1/n) Σ_{t<n-k} (x_t - x̄)(x_{t+k} - x̄), computed by FFT.
    All NaN when the series is constant.
    """
    arr = check_finite("x", x).ravel()
    n = arr.size
    dev = arr - arr.mean()
    nfft = 1 << (2 * n - 1).bit_length()  # zero padding: a linear, not circular, correlation
    f = np.fft.rfft(dev, nfft)
    c = np.fft.irfft(f * np.conj(f), nfft)[:n] / n
    if c[0] <= 0.0:
        return np.full(n, np.nan)
    return c / c[0]


def effective_sample_size(x) -> float:
    """n_eff = n / (1 + 2 Σ_{k>=1} ρ_k) of a 1-D series (n,), e.g. a learning curve.

    The sum is truncated by Geyer's (1992) initial positive sequence: with
    Γ_m = ρ_{2m} + ρ_{2m+1}, it keeps Γ_0, Γ_1, ... up to the last one before the
    first Γ_m <= 0, and 1 + 2 Σ_{k>=1} ρ_k = -1 + 2 Σ Γ_m. NaN for a constant series.
    A series with a trend counts as strongly autocorrelated, as it should: its
    episodes are not independent draws around one mean.
    """
    rho = autocorrelation(x)
    n = rho.size
    if not np.isfinite(rho[0]):
        return float("nan")
    m = n // 2
    if m == 0:  # one value: nothing to correlate
        return float(n)
    gamma = rho[: 2 * m: 2] + rho[1: 2 * m: 2]  # (m,) Γ_0 .. Γ_{m-1}
    nonpos = np.flatnonzero(gamma <= 0.0)
    keep = gamma[: nonpos[0]] if nonpos.size else gamma
    tau = -1.0 + 2.0 * keep.sum() if keep.size else 1.0
    return float(n / tau)


def _check_power(alpha: float, power: float) -> None:
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha!r}")
    if not 0.0 < power < 1.0:
        raise ValueError(f"power must lie in (0, 1), got {power!r}")


def seeds_for_power_proportions(p1: float, p2: float, alpha: float = 0.05,
                                power: float = 0.8) -> int | None:
    """Seeds per agent for a two-sided test of p1 = p2 to reach `power` at level alpha.

    The normal-approximation two-proportion formula without continuity correction
    (Fleiss, Statistical Methods for Rates and Proportions, eq. 4.14):
    n = (z_{1-α/2} √(2 p̄ (1-p̄)) + z_{power} √(p1(1-p1) + p2(1-p2)))² / (p1 - p2)²,
    p̄ = (p1 + p2) / 2, rounded up. None when p1 == p2 (no sample size suffices).
    """
    _check_power(alpha, power)
    for name, p in (("p1", p1), ("p2", p2)):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{name} must lie in [0, 1], got {p!r}")
    if p1 == p2:
        return None
    pbar = (p1 + p2) / 2.0
    za, zb = _sps.norm.ppf(1.0 - alpha / 2.0), _sps.norm.ppf(power)
    root = za * math.sqrt(2.0 * pbar * (1.0 - pbar)) + zb * math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
    return max(2, math.ceil(root ** 2 / (p1 - p2) ** 2 - 1e-9))


def ttest_power(d: float, n: int, alpha: float = 0.05) -> float:
    """Power of the two-sided two-sample Student t-test, n per group, effect size d.

    Under the alternative t follows a noncentral t with df = 2n - 2 and noncentrality
    d·√(n/2); power = P(|T| > t_{1-α/2, df}) from scipy.stats.nct.
    """
    df = 2 * n - 2
    crit = _sps.t.ppf(1.0 - alpha / 2.0, df)
    nc = abs(d) * math.sqrt(n / 2.0)
    return float(_sps.nct.sf(crit, df, nc) + _sps.nct.cdf(-crit, df, nc))


def seeds_for_power_ttest(d: float, alpha: float = 0.05, power: float = 0.8,
                          n_max: int = 10**7) -> int | None:
    """Smallest seeds per agent n >= 2 at which the two-sided two-sample t-test of an
    effect of Cohen's d reaches `power` (ttest_power). Found by doubling, then
    bisection (power grows with n). None when d == 0 or n would exceed n_max.
    """
    _check_power(alpha, power)
    if not math.isfinite(d):
        raise ValueError(f"d must be finite, got {d!r}")
    if d == 0.0:
        return None
    lo, hi = 1, 2  # power(lo) < target (n = 1 has no test), test hi
    while ttest_power(d, hi, alpha) < power:
        lo, hi = hi, hi * 2
        if hi > 2 * n_max:
            return None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ttest_power(d, mid, alpha) >= power:
            hi = mid
        else:
            lo = mid
    return hi if hi <= n_max else None


def cohens_d(a, b) -> float:
    """(mean(b) - mean(a)) / pooled sd (ddof=1). a, b: (seeds,), 2 or more each.
    ±inf when the pooled sd is zero and the means differ, NaN when both hold equal values."""
    a, b = _two_sample(a, b)
    na, nb = a.size, b.size
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    diff = b.mean() - a.mean()
    if sp == 0.0:
        return float("nan") if diff == 0.0 else math.copysign(float("inf"), diff)
    return float(diff / sp)
