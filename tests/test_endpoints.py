"""Tests for the report's endpoint statistics (apfjax.analysis.stats): Boschloo and
Fisher against scipy and a grid computation, McNemar against scipy's binomial test on
the discordant pairs, Newcombe's interval against the values published with it, the
log-rank test against a hand-built table, exact Fisher and McNemar power against Monte
Carlo, Holm's step-down by hand, and the failure anatomy on synthetic curves."""
import math

import numpy as np
import pytest
from scipy import stats as sps

from apfjax.analysis import stats

# ------------------------------------------------------------------ Boschloo


def _grid_boschloo(fa, na, fb, nb, grid=4001):
    """Boschloo's two-sided p from its definition: each agent's failures are binomial
    with a common rate π; the statistic is Fisher's one-sided p (a hypergeometric tail
    given the total); p_less = max over a grid of π of the probability of a statistic
    at most the observed one, likewise p_greater, and p = min(1, 2 min(p_less, p_greater))."""
    xa = np.arange(na + 1)[:, None]
    xb = np.arange(nb + 1)[None, :]
    k = xa + xb
    less = sps.hypergeom.cdf(xa, na + nb, na, k)       # P(X <= x_a | total k)
    greater = sps.hypergeom.sf(xa - 1, na + nb, na, k)  # P(X >= x_a | total k)
    pi = np.linspace(0.0, 1.0, grid)
    pa = sps.binom.pmf(np.arange(na + 1)[None, :], na, pi[:, None])  # (grid, na+1)
    pb = sps.binom.pmf(np.arange(nb + 1)[None, :], nb, pi[:, None])

    def sup(stat):
        extreme = (stat <= stat[fa, fb] * (1 + 1e-9)).astype(float)
        return np.max(np.einsum("gi,ij,gj->g", pa, extreme, pb))
    return min(1.0, 2.0 * min(sup(less), sup(greater)))


@pytest.mark.parametrize("fa,na,fb,nb", [(6, 20, 2, 20), (5, 20, 7, 20), (0, 3, 3, 3),
                                         (3, 10, 1, 12), (30, 100, 10, 100)])
def test_boschloo_matches_scipy_and_its_definition(fa, na, fb, nb):
    got = stats.boschloo_failures(fa, na, fb, nb)
    table = [[fa, na - fa], [fb, nb - fb]]
    assert got["table"] == table
    # scipy takes each binomial sample (agent) as a column
    ref = sps.boschloo_exact(np.array(table).T)
    assert got["p"] == pytest.approx(ref.pvalue, rel=1e-12)
    grid = _grid_boschloo(fa, na, fb, nb)
    assert grid <= got["p"] * (1 + 1e-6)            # a grid maximum is below the supremum
    assert got["p"] == pytest.approx(grid, rel=2e-3, abs=1e-9)
    # never less powerful than Fisher's test on the same table
    assert got["p"] <= sps.fisher_exact(table).pvalue + 1e-12


def test_boschloo_paper_counts_and_bad_input():
    """6/20 vs 2/20 (the paper's failures): Fisher p = 0.235, Boschloo's smaller."""
    got = stats.boschloo_failures(6, 20, 2, 20)
    assert stats.fisher_failures(6, 20, 2, 20)["p"] == pytest.approx(0.2351, abs=1e-4)
    assert got["p"] < 0.2351
    with pytest.raises(ValueError):
        stats.boschloo_failures(3, 2, 0, 2)


# ------------------------------------------------------------------ Newcombe


@pytest.mark.parametrize("ka,na,kb,nb,lo,hi", [
    # Newcombe (1998), Table II, method 10, written as (second) - (first)
    (48, 80, 56, 70, 0.0524, 0.3339),
    (3, 10, 9, 10, 0.1705, 0.8090),
    (2, 7, 6, 7, 0.0582, 0.8062),
    (0, 29, 5, 56, -0.0381, 0.1926),
])
def test_rate_difference_ci_matches_newcombe_1998(ka, na, kb, nb, lo, hi):
    d, got_lo, got_hi = stats.rate_difference_ci(ka, na, kb, nb, 0.95)
    assert d == pytest.approx(kb / nb - ka / na)
    assert got_lo == pytest.approx(lo, abs=5e-5) and got_hi == pytest.approx(hi, abs=5e-5)


def test_rate_difference_ci_at_the_bounds():
    d, lo, hi = stats.rate_difference_ci(0, 20, 0, 20)
    assert d == 0.0 and lo < 0.0 < hi
    d, lo, hi = stats.rate_difference_ci(20, 20, 0, 20)
    assert d == -1.0 and lo == pytest.approx(-1.0) and hi < -0.7


# ------------------------------------------------------------------ time to threshold


def test_first_reach_needs_a_full_window():
    x = np.array([
        [1, 0, 0, 0, 0, 0, 0, 0],  # one lucky first success: 100% of a 1-episode prefix
        [0, 0, 1, 1, 0, 0, 0, 0],  # window 4 at episode 4: 2/4 = threshold, reached
        [0, 0, 0, 0, 0, 1, 1, 1],  # 2/4 first at episode 7
        [0, 0, 0, 0, 0, 0, 0, 0],
    ], dtype=float)
    episodes, reached = stats.first_reach(x, 4, 0.5)
    assert episodes.tolist() == [8, 4, 7, 8]
    assert reached.tolist() == [False, True, True, False]
    # a window longer than the run is clipped: only the whole run counts
    episodes, reached = stats.first_reach(x, 100, 0.25)
    assert reached.tolist() == [False, True, True, False] and episodes.tolist() == [8, 8, 8, 8]


def test_failure_anatomy_on_synthetic_curves():
    """Six seeds of 40 episodes, windows of 10, threshold 0.5."""
    e = 40
    never = np.zeros(e)
    learns = (np.arange(e) >= 10).astype(float)
    collapses = ((np.arange(e) >= 5) & (np.arange(e) < 20)).astype(float)
    lucky = np.zeros(e)
    lucky[:3] = 1.0                                  # 3/10 in its first full window
    at_threshold_then_drops = np.zeros(e)
    at_threshold_then_drops[10:15] = 1.0             # exactly 5/10: reaches 0.5
    ends_at_threshold = np.zeros(e)
    ends_at_threshold[-5:] = 1.0                     # last 10: 5/10, not a failure
    x = np.stack([never, learns, collapses, lucky, at_threshold_then_drops, ends_at_threshold])
    parts = stats.failure_anatomy(x, 0.5, last_window=10, smooth_window=10)
    assert parts == {"failed": [0, 2, 3, 4], "never_learned": [0, 3], "collapsed": [2, 4]}
    assert sorted(parts["never_learned"] + parts["collapsed"]) == parts["failed"]
    # with the return-style threshold and windows of different lengths the split still partitions
    rng = np.random.default_rng(0)
    y = (rng.random((30, 60)) < rng.random((30, 1))).astype(float)
    parts = stats.failure_anatomy(y, 0.5, last_window=7, smooth_window=13)
    assert sorted(parts["never_learned"] + parts["collapsed"]) == parts["failed"]
    assert parts["failed"] == stats.count_failures(stats.last_window_mean(y, 7), 0.5)[1]


# ------------------------------------------------------------------ log-rank


def test_log_rank_against_a_hand_table():
    """A: events at 3, 5, 8, censored at 6. B: events at 2, 4, 4, censored at 9.
    At each event time t: N_a, N at risk just before t, O_a, O events at t, read off by
    hand. E_a = O N_a / N, V = O (N_a/N)(1 - N_a/N)(N - O)/(N - 1), z = Σ(O_a - E_a)/√ΣV."""
    table = [  # t, N_a, N, O_a, O
        (2, 4, 8, 0, 1),
        (3, 4, 7, 1, 1),
        (4, 3, 6, 0, 2),
        (5, 3, 4, 1, 1),
        (8, 1, 2, 1, 1),
    ]
    o_minus_e = sum(oa - o * na / n for _, na, n, oa, o in table)
    var = sum(o * (na / n) * (1 - na / n) * (n - o) / (n - 1) for _, na, n, oa, o in table)
    z = o_minus_e / math.sqrt(var)
    assert o_minus_e == pytest.approx(3 - (0.5 + 4 / 7 + 1 + 0.75 + 0.5))
    got = stats.log_rank([3, 5, 6, 8], [True, True, False, True],
                         [2, 4, 4, 9], [True, True, True, False])
    assert got["statistic"] == pytest.approx(z, rel=1e-12)
    assert got["chi2"] == pytest.approx(z * z, rel=1e-12)
    assert got["p"] == pytest.approx(2 * sps.norm.sf(abs(z)), rel=1e-10)
    assert got["statistic"] < 0  # A has fewer events than expected: B reaches it sooner
    assert stats.log_rank([5, 5], [False, False], [5, 5], [False, False])["p"] is None


def test_kaplan_meier_by_hand():
    """Times 2, 4, 4, 6 (censored), 9 (censored), 9. At 2, 6 at risk and 1 event:
    S = 5/6; at 4, 5 at risk and 2 events: 5/6 · 3/5 = 1/2; at 9, 2 at risk and 1
    event: 1/2 · 1/2 = 1/4."""
    episodes = [2, 4, 4, 6, 9, 9]
    reached = [True, True, True, False, False, True]
    t, s = stats.kaplan_meier(episodes, reached)
    np.testing.assert_allclose(s[np.searchsorted(t, [2, 4, 9])], [5 / 6, 0.5, 0.25])
    assert stats.kaplan_meier_median(episodes, reached) == 4.0
    assert stats.kaplan_meier_median([3, 8, 8], [True, False, False]) is None


# ------------------------------------------------------------------ exact Fisher power


@pytest.mark.parametrize("n", [1, 7, 23])
def test_fisher_pvalue_table_matches_scipy(n):
    table = stats.fisher_pvalues_equal_n(n)
    assert table.shape == (n + 1, n + 1) and not table.flags.writeable
    for a in range(n + 1):
        for b in range(n + 1):
            ref = sps.fisher_exact([[a, n - a], [b, n - b]]).pvalue
            assert table[a, b] == pytest.approx(ref, rel=1e-9, abs=1e-300)


def test_fisher_exact_power_against_monte_carlo():
    n, pa, pb, draws = 25, 0.3, 0.1, 40000
    rng = np.random.default_rng(1)
    xa, xb = rng.binomial(n, pa, draws), rng.binomial(n, pb, draws)
    pvalue = {}
    for key in set(zip(xa.tolist(), xb.tolist())):
        a, b = key
        pvalue[key] = sps.fisher_exact([[a, n - a], [b, n - b]]).pvalue
    mc = np.mean([pvalue[k] <= 0.05 for k in zip(xa.tolist(), xb.tolist())])
    exact = stats.fisher_exact_power(pa, pb, n, 0.05)
    se = math.sqrt(exact * (1 - exact) / draws)
    assert abs(mc - exact) < 4 * se


def test_seeds_for_power_fisher_for_the_papers_effect():
    """30% vs 10% failures: power 0.75 at the normal approximation's 62 seeds, first
    >= 0.8 at 69; the power saw-tooths, so the answer is the first n, not a bisection."""
    assert stats.seeds_for_power_proportions(0.3, 0.1) == 62
    assert stats.fisher_exact_power(0.3, 0.1, 62) == pytest.approx(0.749, abs=5e-4)
    assert stats.seeds_for_power_fisher(0.3, 0.1) == 69
    assert all(stats.fisher_exact_power(0.3, 0.1, n) < 0.8 for n in range(2, 69))
    assert stats.fisher_exact_power(0.3, 0.1, 69) >= 0.8
    assert stats.fisher_exact_power(0.3, 0.1, 24) > stats.fisher_exact_power(0.3, 0.1, 25)
    assert stats.seeds_for_power_fisher(0.3, 0.1) == stats.seeds_for_power_fisher(0.1, 0.3)
    assert stats.seeds_for_power_fisher(0.2, 0.2) is None
    assert stats.seeds_for_power_fisher(0.25, 0.35, n_max=50) is None
    # no effect: the power is the test's size, at most alpha
    assert stats.fisher_exact_power(0.3, 0.3, 40) <= 0.05


# ------------------------------------------------------------------ McNemar, paired by seed id


@pytest.mark.parametrize("a_only,b_only", [(0, 0), (0, 1), (2, 0), (3, 10), (7, 7), (12, 4), (0, 25), (31, 52)])
def test_mcnemar_matches_scipys_binomial_test_on_the_discordant_pairs(a_only, b_only):
    got = stats.mcnemar_exact(a_only, b_only, both=5, neither=40)
    m = a_only + b_only
    ref = 1.0 if m == 0 else sps.binomtest(a_only, m, 0.5, alternative="two-sided").pvalue
    assert got["p"] == pytest.approx(ref, rel=1e-12)
    assert (got["a_only"], got["b_only"], got["both"], got["neither"]) == (a_only, b_only, 5, 40)
    assert stats.mcnemar_exact(b_only, a_only)["p"] == pytest.approx(got["p"], rel=1e-12)  # symmetric


def test_mcnemar_refuses_bad_counts():
    with pytest.raises(ValueError, match="a_only must be a count"):
        stats.mcnemar_exact(-1, 2)
    with pytest.raises(ValueError, match="neither must be a count"):
        stats.mcnemar_exact(1, 2, 0, 1.5)


def test_paired_outcomes_pair_by_seed_id_not_by_position():
    """Arm b lists the same seeds in another order (as pooled parts may): seed 7 failed
    in both, 3 in a only, 9 in b only, 5 in neither."""
    cells = stats.paired_outcomes([3, 5, 7, 9], [3, 7], [9, 7, 5, 3], [9, 7])
    assert cells == {"a_only": 1, "b_only": 1, "both": 1, "neither": 1}
    # b fails 9 and 5, at its positions 0 and 2; by position they would be a's 3 and 7
    cells = stats.paired_outcomes([3, 5, 7, 9], [3, 7], [9, 7, 5, 3], [9, 5])
    assert cells == {"a_only": 2, "b_only": 2, "both": 0, "neither": 0}


def test_paired_outcomes_refuse_arms_with_other_seed_ids():
    for ids_b, match in (([0, 1, 2, 4], r"only in the first 3, only in the second 4"),
                         ([0, 1, 2], r"only in the first 3, only in the second none"),
                         ([0, 1, 1, 2, 3], "repeats a seed id")):
        with pytest.raises(ValueError, match=match) as err:
            stats.paired_outcomes([0, 1, 2, 3], [1], ids_b, [])
        assert "\n" not in str(err.value) and "allowed: " in str(err.value)  # one line, what is allowed
    with pytest.raises(ValueError, match=r"failed seed ids \[8\] are not among"):
        stats.paired_outcomes([0, 1], [8], [0, 1], [])


def test_mcnemar_power_the_plans_reference_values():
    """30% vs 10% failures, the arms independent: within 0.01 of Fisher's power."""
    for alpha, mcnemar, fisher in ((0.05, 0.929, 0.935), (0.025, 0.889, 0.891)):
        assert stats.mcnemar_exact_power(0.3, 0.1, 100, alpha) == pytest.approx(mcnemar, abs=5e-4)
        assert stats.fisher_exact_power(0.3, 0.1, 100, alpha) == pytest.approx(fisher, abs=5e-4)
    assert stats.seeds_for_power_mcnemar(0.3, 0.1) == 71
    assert all(stats.mcnemar_exact_power(0.3, 0.1, n) < 0.8 for n in range(2, 71))
    assert stats.seeds_for_power_mcnemar(0.2, 0.2) is None
    assert stats.mcnemar_exact_power(0.3, 0.3, 60) <= 0.05  # no effect: at most the test's size
    assert stats.mcnemar_exact_power(0.0, 0.0, 10) == 0.0  # never a discordant pair


@pytest.mark.parametrize("n,pa,pb,alpha", [(100, 0.3, 0.1, 0.025), (30, 0.5, 0.2, 0.05)])
def test_mcnemar_power_against_monte_carlo(n, pa, pb, alpha):
    """Independent arms simulated seed by seed; each simulated study tested with scipy's
    binomtest on its discordant pairs."""
    draws = 40000
    rng = np.random.default_rng(4)
    fa, fb = rng.random((draws, n)) < pa, rng.random((draws, n)) < pb
    a_only, b_only = (fa & ~fb).sum(1), (~fa & fb).sum(1)
    pvalue = {(k, m - k): (1.0 if m == 0 else sps.binomtest(k, m, 0.5).pvalue)
              for k, m in set(zip(a_only.tolist(), (a_only + b_only).tolist()))}
    mc = np.mean([pvalue[key] <= alpha for key in zip(a_only.tolist(), b_only.tolist())])
    exact = stats.mcnemar_exact_power(pa, pb, n, alpha)
    assert abs(mc - exact) < 4 * math.sqrt(exact * (1 - exact) / draws), (mc, exact)


# ------------------------------------------------------------------ Holm


@pytest.mark.parametrize("p,alpha,levels,adjusted,reject", [
    ([0.01, 0.03], 0.05, [0.025, 0.05], [0.02, 0.03], [True, True]),    # both rejected
    ([0.03, 0.01], 0.05, [0.05, 0.025], [0.03, 0.02], [True, True]),    # order given is kept
    ([0.02, 0.06], 0.05, [0.025, 0.05], [0.04, 0.06], [True, False]),   # the second above 0.05
    ([0.03, 0.04], 0.05, [0.025, 0.05], [0.06, 0.06], [False, False]),  # 0.03 > 0.025: stop
    ([0.001, 0.2, 0.011], 0.05, [0.05 / 3, 0.05, 0.025], [0.003, 0.2, 0.022], [True, False, True]),
])
def test_holm_step_down_by_hand(p, alpha, levels, adjusted, reject):
    got = stats.holm(p, alpha)
    assert got["levels"] == pytest.approx(levels) and got["adjusted"] == pytest.approx(adjusted)
    assert got["reject"] == reject
    assert got["reject"] == [a <= alpha for a in got["adjusted"]]


def test_holm_refuses_bad_input():
    with pytest.raises(ValueError, match="must lie in"):
        stats.holm([0.2, 1.5])
    with pytest.raises(ValueError, match="alpha"):
        stats.holm([0.2], 0.0)


# ------------------------------------------------------------------ paired t-tests


def test_paired_ttest_is_the_one_sample_t_of_the_differences():
    rng = np.random.default_rng(5)
    a = rng.normal(size=12)
    b = a + 0.4 + rng.normal(scale=0.3, size=12)
    d = b - a
    t = d.mean() / (d.std(ddof=1) / math.sqrt(12))
    got = stats.paired_ttest(a, b)
    assert got["t"] == pytest.approx(t) and got["df"] == 11
    assert got["p"] == pytest.approx(2 * sps.t.sf(abs(t), 11))
    same = np.arange(6.0)
    assert math.isnan(stats.paired_ttest(same, same + 1.0)["t"])  # every difference the same
    with pytest.raises(ValueError, match="equal sizes"):
        stats.paired_ttest(a, b[:5])


# ------------------------------------------------------------------ bootstrap of the mean


def test_mean_bootstrap_equals_hand_rolled_numpy():
    x = np.random.default_rng(2).normal(size=9)
    got = stats.mean_bootstrap_ci(x, samples=500, ci=0.9, seed=3)
    rng = np.random.default_rng(3)
    boot = np.array([x[rng.integers(0, 9, size=9)].mean() for _ in range(500)])
    assert got[0] == pytest.approx(x.mean())
    assert got[1:] == (pytest.approx(np.quantile(boot, 0.05)), pytest.approx(np.quantile(boot, 0.95)))
