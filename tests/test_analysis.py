"""Tests for apfjax.analysis: statistics against hand computations and scipy,
plus end-to-end reports on synthetic run directories."""
import json
import math

import numpy as np
import pytest
import yaml
from scipy import stats as sps

from apfjax import config as config_lib, metric_names, run_files
from apfjax.analysis import plots, stats
from apfjax.analysis.markdown import summary_lines
from apfjax.analysis.report import (agent_pairs, compute_stats, main, render_markdown,
                                    report_settings, write_report)


def _hand_moving_average(x, w):
    return np.array([np.mean(x[max(0, i - w + 1): i + 1]) for i in range(len(x))])


# ------------------------------------------------------------------ moving average

@pytest.mark.parametrize("w", [1, 2, 3, 7, 10, 25])
def test_moving_average_matches_hand_loop(w):
    x = np.random.default_rng(1).normal(size=10)
    np.testing.assert_allclose(stats.moving_average(x, w), _hand_moving_average(x, w))


def test_moving_average_partial_windows_exact():
    out = stats.moving_average([1.0, 2.0, 3.0, 4.0], 3)
    np.testing.assert_allclose(out, [1.0, 1.5, 2.0, 3.0])
    # Window longer than the data: a running mean of everything so far.
    np.testing.assert_allclose(stats.moving_average([2.0, 4.0, 6.0], 100), [2.0, 3.0, 4.0])


def test_moving_average_last_axis_batched():
    x = np.arange(12.0).reshape(3, 4)
    out = stats.moving_average(x, 2)
    assert out.shape == x.shape
    for row, got in zip(x, out):
        np.testing.assert_allclose(got, _hand_moving_average(row, 2))


@pytest.mark.parametrize("w", [0, -1, 1.5])
def test_moving_average_bad_window(w):
    with pytest.raises(ValueError):
        stats.moving_average([1.0, 2.0], w)


def test_seed_curves():
    x = np.array([[0.0, 2.0, 4.0], [2.0, 4.0, 6.0]])
    mean, std = stats.seed_curves(x, 2)
    # per-seed MAs: [0,1,3] and [2,3,5]
    np.testing.assert_allclose(mean, [1.0, 2.0, 4.0])
    np.testing.assert_allclose(std, [1.0, 1.0, 1.0])


# ------------------------------------------------------------------ last window

def test_last_window_mean_and_sorting():
    x = np.array([[0.0, 0.0, 10.0, 20.0], [5.0, 5.0, -1.0, -3.0], [1.0, 1.0, 1.0, 1.0]])
    lw = stats.last_window_mean(x, 2)
    np.testing.assert_allclose(lw, [15.0, -2.0, 1.0])
    np.testing.assert_allclose(np.sort(lw), [-2.0, 1.0, 15.0])
    # Clipped: a window over the length means the whole run.
    np.testing.assert_allclose(stats.last_window_mean(x, 100), x.mean(axis=1))


# ------------------------------------------------------------------ t-tests

def test_student_ttest_matches_scipy_and_formula():
    rng = np.random.default_rng(2)
    a, b = rng.normal(0.0, 1.0, 40), rng.normal(0.7, 1.5, 55)
    got = stats.student_ttest(a, b)
    ref = sps.ttest_ind(a, b, equal_var=True)
    assert got["t"] == pytest.approx(ref.statistic, rel=1e-12)
    assert got["p"] == pytest.approx(ref.pvalue, rel=1e-12)

    na, nb = len(a), len(b)
    sp2 = ((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2)
    t = (a.mean() - b.mean()) / math.sqrt(sp2 * (1 / na + 1 / nb))
    p = 2 * sps.t.sf(abs(t), na + nb - 2)
    assert got["t"] == pytest.approx(t, rel=1e-12)
    assert got["p"] == pytest.approx(p, rel=1e-10)
    assert got["t"] < 0  # a worse first sample gives negative t, as in the paper


def test_ttests_need_two_values():
    for ttest in (stats.student_ttest, stats.paired_ttest):
        with pytest.raises(ValueError):
            ttest([1.0], [1.0, 2.0])


# ------------------------------------------------------------------ IQM

def test_iqm_known_value():
    assert stats.iqm(np.arange(100)) == pytest.approx(49.5)
    # Outliers in the outer quartiles do not move it.
    x = np.arange(8.0)
    x[0], x[-1] = -1e6, 1e6
    assert stats.iqm(x) == pytest.approx(np.mean(np.arange(2.0, 6.0)))


def test_iqm_bootstrap_ci_contains_and_reproducible():
    x = np.random.default_rng(3).normal(size=20)
    m, lo, hi = stats.iqm_bootstrap_ci(x, samples=500, ci=0.95, seed=7)
    assert m == pytest.approx(stats.iqm(x))
    assert lo <= m <= hi and lo < hi
    assert stats.iqm_bootstrap_ci(x, samples=500, ci=0.95, seed=7) == (m, lo, hi)
    assert stats.iqm_bootstrap_ci(x, samples=500, ci=0.95, seed=8) != (m, lo, hi)
    _, lo50, hi50 = stats.iqm_bootstrap_ci(x, samples=500, ci=0.5, seed=7)
    assert lo <= lo50 <= hi50 <= hi


# ------------------------------------------------------------------ failures

def test_count_failures_strictly_below():
    last = np.array([-20.0, -20.0001, -19.9, -100.0, 0.0])
    n, idx = stats.count_failures(last, -20.0)
    assert n == 2 and idx == [1, 3]


# ------------------------------------------------------------------ non-finite

@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_raises(bad):
    x = np.array([1.0, bad, 3.0])
    with pytest.raises(ValueError, match="last_means"):
        stats.count_failures(x, 0.0)
    with pytest.raises(ValueError, match="x"):
        stats.moving_average(x, 2)
    with pytest.raises(ValueError):
        stats.student_ttest(x, [1.0, 2.0])
    with pytest.raises(ValueError):
        stats.iqm(x)


# ------------------------------------------------------------------ end to end

AGENTS = ["ddpg", "apf_ddpg"]
S, E, LAST = 3, 30, 10
THRESHOLD = -20.0


def _synthetic_run(path):
    """DDPG: seeds 0 and 2 stay near -50 (failures), seed 1 learns to -2.
    APF-DDPG: every seed learns to about -1, so no failures and a negative t."""
    rng = np.random.default_rng(0)
    ep = np.arange(E)
    ddpg = np.stack([
        -50.0 + rng.normal(0, 1, E),
        -50.0 + 48.0 * np.minimum(ep / 15, 1) + rng.normal(0, 0.5, E),
        -45.0 + rng.normal(0, 1, E),
    ])
    apf = np.stack([-40.0 + 39.0 * np.minimum(ep / (8 + s), 1) + rng.normal(0, 0.3, E)
                    for s in range(S)])
    env_return = np.stack([ddpg, apf])
    success = env_return > -3.0
    collision = env_return < -49.0
    length = np.where(success, 20, 100).astype(np.int64)
    np.savez(
        path / "metrics.npz",
        agents=np.array(AGENTS),
        env_return=env_return,
        shaped_return=env_return + 0.5,
        length=length,
        success=success,
        collision=collision,
        final_distance=np.where(success, 0.05, 0.6),
        apf_updates=np.stack([np.zeros((S, E), int), np.tile(ep + 1, (S, 1))]),
    )
    config = {
        "preset": "paper",
        "env": {"step_mode": "kinematic", "goal": "fixed", "observation": "paper",
                "collision": "authors", "max_steps": 100},
        "train": {"seeds": S, "episodes": E},
        "report": {"smooth_window": 5, "last_window": LAST, "failure_threshold": THRESHOLD,
                   "ttest_on": "raw", "bootstrap_samples": 300, "ci": 0.9, "seed": 0},
    }
    (path / "config.yaml").write_text(yaml.safe_dump(config))
    return env_return, success


@pytest.fixture(scope="module")
def synthetic_report(tmp_path_factory):
    """(run directory, env_return, success, stats) of one report of _synthetic_run."""
    path = tmp_path_factory.mktemp("synthetic")
    env_return, success = _synthetic_run(path)
    return path, env_return, success, write_report(path)


def test_write_report_end_to_end(synthetic_report):
    tmp_path, env_return, success, st = synthetic_report

    names = ["stats.json", "report.md"] + [f"fig_{k}.{e}" for k in
                                           ("returns", "last100", "success", "length")
                                           for e in ("png", "pdf")]
    for name in names:
        p = tmp_path / name
        assert p.is_file() and p.stat().st_size > 0, name
    assert not list(tmp_path.glob("*.tmp")), "temp files left behind"

    on_disk = json.loads((tmp_path / "stats.json").read_text())
    assert on_disk == st
    assert on_disk["agents"] == AGENTS and on_disk["seeds"] == S and on_disk["episodes"] == E

    curves = env_return.mean(axis=1)
    ref = sps.ttest_ind(curves[0], curves[1], equal_var=True)
    assert on_disk["ttest"]["on"] == "raw"
    assert on_disk["ttest"]["t"] == pytest.approx(ref.statistic, rel=1e-9)
    assert on_disk["ttest"]["p"] == pytest.approx(ref.pvalue, rel=1e-9)
    assert on_disk["ttest"]["t"] < 0

    last = env_return[..., -LAST:].mean(axis=-1)
    d = last[1] - last[0]  # paired by seed: the one-sample t of the differences, by hand
    t_hand = d.mean() / (d.std(ddof=1) / np.sqrt(S))
    assert on_disk["paired_t"]["t"] == pytest.approx(t_hand, rel=1e-9)
    assert on_disk["paired_t"]["p"] == pytest.approx(2 * sps.t.sf(abs(t_hand), S - 1), rel=1e-9)
    assert on_disk["paired_t"]["on"] == "last_window_mean" and "welch" not in on_disk

    fa = on_disk["failures"]
    assert fa["ddpg"] == 2 and fa["apf_ddpg"] == 0
    assert fa["seeds"] == {"ddpg": [0, 2], "apf_ddpg": []}
    assert fa["threshold"] == THRESHOLD and fa["window"] == LAST
    assert str(LAST) in fa["criterion"] and "-20" in fa["criterion"]

    for i, a in enumerate(AGENTS):
        f = on_disk["final"][a]
        np.testing.assert_allclose(f["last_window_mean"], last[i])
        assert f["mean"] == pytest.approx(last[i].mean())
        assert f["std"] == pytest.approx(last[i].std())
        assert f["success_rate_last_window"] == pytest.approx(success[i, :, -LAST:].mean())
        q = on_disk["iqm"][a]
        assert q["iqm"] == pytest.approx(sps.trim_mean(last[i], 0.25))
        assert q["ci_low"] <= q["iqm"] <= q["ci_high"]
        assert q["ci"] == 0.9 and q["samples"] == 300

    md = (tmp_path / "report.md").read_text()
    assert "2/3" in md and "0/3" in md and "-19.1" in md and "6/20" in md
    assert fa["criterion"] in md
    assert "The paired t-test takes the seeds as the samples" in md and "Welch" not in md
    for k in ("returns", "last100", "success", "length"):
        assert f"(fig_{k}.png)" in md


def test_report_smoothed_clipped_and_single_agent(tmp_path, capsys):
    env_return, _ = _synthetic_run(tmp_path)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["report"] = {"ttest_on": "smoothed"}  # other keys fall back to defaults (100)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert main([str(tmp_path)]) == 0
    st = json.loads((tmp_path / "stats.json").read_text())
    assert st["windows"]["smooth"]["used"] == E and st["windows"]["last"]["used"] == E
    curves = stats.moving_average(env_return, E).mean(axis=1)
    assert st["ttest"]["t"] == pytest.approx(sps.ttest_ind(curves[0], curves[1]).statistic)
    assert "t = " in capsys.readouterr().out

    # One agent, one seed: two-sample tests are null, everything else still written.
    one = tmp_path / "one"
    one.mkdir()
    np.savez(one / "metrics.npz", agents=np.array(["ddpg"]),
             env_return=env_return[:1, :1], success=np.zeros((1, 1, E), bool))
    st1 = write_report(one)
    assert st1["ttest"]["t"] is None and st1["paired_t"]["p"] is None
    text = (one / "stats.json").read_text()
    assert "NaN" not in text
    md = (one / "report.md").read_text()
    assert "unavailable" in md and "needs an agent X and its APF variant apf_X" in md
    assert st1["comparisons"] == [] and st1["pairs"] == []
    assert (one / "fig_returns.png").stat().st_size > 0


def test_figures_tick_whole_episodes_and_name_the_window_they_use(tmp_path, monkeypatch):
    """The smoke run's shape, 20 episodes and a last window of 5: every figure over
    episodes has integer ticks only; fig_last100's title names the window used out of
    the run's episodes: report.last_window, or all the episodes when the run is shorter
    (the paper's 100)."""
    figures = {}
    save = plots._save

    def keep(fig, out_dir, stem):
        figures[stem] = fig
        return save(fig, out_dir, stem)

    monkeypatch.setattr(plots, "_save", keep)
    _synthetic_run(tmp_path)
    n = 20
    with np.load(tmp_path / "metrics.npz") as npz:
        short = {k: (npz[k] if k == "agents" else npz[k][..., :n]) for k in npz.files}
    np.savez(tmp_path / "metrics.npz", **short)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["train"]["episodes"], cfg["report"]["last_window"] = n, 5
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    write_report(tmp_path)
    assert set(figures) == {"fig_returns", "fig_last100", "fig_success", "fig_length", "fig_time_to_success"}
    for stem, fig in figures.items():
        ax = fig.axes[0]
        low, high = ax.get_xlim()
        ticks = [t for t in ax.get_xticks() if low <= t <= high]
        assert len(ticks) >= 2 and all(float(t).is_integer() for t in ticks), (stem, ticks)
    title = figures["fig_last100"].axes[0].get_title()
    assert title == "Final performance per seed: mean return over the last 5 of 20 episodes", title
    cfg["report"]["last_window"] = 100
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    write_report(tmp_path)
    assert figures["fig_last100"].axes[0].get_title().endswith("the last 20 of 20 episodes")


# ------------------------------------------------------------------ Fisher

def _hand_fisher_p(table):
    """Two-sided Fisher p from the hypergeometric law written out with math.comb:
    the sum of the probabilities of every table with the same margins that is at
    most as likely as the observed one."""
    (a, b), (c, d) = table
    r1, c1, n = a + b, a + c, a + b + c + d
    prob = {x: math.comb(c1, x) * math.comb(n - c1, r1 - x) / math.comb(n, r1)
            for x in range(max(0, r1 + c1 - n), min(r1, c1) + 1)}
    return sum(p for p in prob.values() if p <= prob[a] * (1 + 1e-7))


@pytest.mark.parametrize("fa,na,fb,nb", [(5, 20, 7, 20), (6, 20, 2, 20), (0, 3, 3, 3), (4, 10, 4, 10)])
def test_fisher_matches_scipy_and_hypergeometric(fa, na, fb, nb):
    got = stats.fisher_failures(fa, na, fb, nb)
    table = [[fa, na - fa], [fb, nb - fb]]
    ref = sps.fisher_exact(table)
    assert got["table"] == table
    assert got["p"] == pytest.approx(ref.pvalue, rel=1e-12)
    assert got["p"] == pytest.approx(_hand_fisher_p(table), rel=1e-9)
    if (na - fa) * fb:
        assert got["odds_ratio"] == pytest.approx(fa * (nb - fb) / ((na - fa) * fb))


def test_fisher_rejects_bad_counts():
    with pytest.raises(ValueError):
        stats.fisher_failures(3, 2, 0, 2)


# ------------------------------------------------------------------ AUC and paired bootstrap

def test_learning_curve_auc_clips_to_the_run():
    x = np.random.default_rng(4).normal(size=(3, 40))
    early, n = stats.learning_curve_auc(x, 10)
    np.testing.assert_allclose(early, x[:, :10].mean(axis=1))
    assert n == 10
    short, n = stats.learning_curve_auc(x, 500)  # a run shorter than the window
    np.testing.assert_allclose(short, x.mean(axis=1))
    assert n == 40
    everything, n = stats.learning_curve_auc(x)
    np.testing.assert_allclose(everything, x.mean(axis=1))


def test_paired_bootstrap_equals_hand_rolled_numpy():
    rng = np.random.default_rng(5)
    a = rng.normal(size=12)
    b = a + 0.3 + rng.normal(0, 0.5, 12)
    got = stats.paired_bootstrap_ci(a, b, samples=700, ci=0.9, seed=11)
    hand_rng = np.random.default_rng(11)
    d = b - a
    boot = np.array([d[hand_rng.integers(0, 12, size=12)].mean() for _ in range(700)])
    assert got[0] == pytest.approx(np.mean(b) - np.mean(a))
    assert got[1] == pytest.approx(np.quantile(boot, 0.05), rel=1e-12)
    assert got[2] == pytest.approx(np.quantile(boot, 0.95), rel=1e-12)


def test_paired_bootstrap_covers_the_true_difference():
    """Over 200 synthetic 20-seed experiments with a true difference of 2, the 95%
    interval covers 2 about 95% of the time (percentile intervals run a little short)."""
    rng = np.random.default_rng(6)
    covered = 0
    for rep in range(200):
        seed_effect = rng.normal(0, 3, 20)  # shared by both agents of a seed
        a = seed_effect + rng.normal(0, 1, 20)
        b = seed_effect + 2.0 + rng.normal(0, 1, 20)
        _, lo, hi = stats.paired_bootstrap_ci(a, b, samples=400, ci=0.95, seed=rep)
        covered += lo <= 2.0 <= hi
    assert 0.88 <= covered / 200 <= 0.99


# ------------------------------------------------------------------ autocorrelation, n_eff

def test_autocorrelation_matches_direct_sum():
    x = np.random.default_rng(7).normal(size=37).cumsum()
    dev = x - x.mean()
    c = np.array([np.sum(dev[: 37 - k] * dev[k:]) / 37 for k in range(37)])
    np.testing.assert_allclose(stats.autocorrelation(x), c / c[0], atol=1e-12)
    assert np.isnan(stats.autocorrelation(np.ones(5))).all()


def _ar1(rho, n, rng):
    """x_t = ρ x_{t-1} + e_t, started from its stationary law (scipy.signal.lfilter)."""
    from scipy.signal import lfilter

    e = rng.normal(size=n)
    e[0] /= math.sqrt(1 - rho ** 2)
    return lfilter([1.0], [1.0, -rho], e)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_n_eff_of_ar1_matches_theory(rho):
    """AR(1): 1 + 2 Σ ρ^k = (1 + ρ) / (1 - ρ), so n_eff = n (1 - ρ) / (1 + ρ)."""
    rng = np.random.default_rng(8)
    n = 20000
    got = np.mean([stats.effective_sample_size(_ar1(rho, n, rng)) for _ in range(8)])
    assert got == pytest.approx(n * (1 - rho) / (1 + rho), rel=0.1)


def test_n_eff_of_a_trend_is_small():
    """A learning curve with a trend: its episodes are far from independent."""
    ep = np.arange(2000)
    curve = -60 + 55 * (1 - np.exp(-ep / 300)) + np.random.default_rng(9).normal(0, 2, 2000)
    assert stats.effective_sample_size(curve) < 50


# ------------------------------------------------------------------ power

@pytest.mark.parametrize("d,n", [(0.2, 394), (0.5, 64), (0.8, 26)])
def test_seeds_for_power_ttest_textbook(d, n):
    """Cohen (1988), Table 2.4.1: n per group for 80% power at two-sided α = 0.05."""
    assert stats.seeds_for_power_ttest(d, 0.05, 0.8) == n
    assert stats.seeds_for_power_ttest(-d, 0.05, 0.8) == n


def _brute_power(d, n, alpha):
    """Power from the definition, without the noncentral t: T = (Z + δ) / √(V/df),
    Z ~ N(0, 1), V ~ χ²(df), so P(|T| > c) = E_V[Φ(δ - c√(V/df)) + Φ(-δ - c√(V/df))],
    integrated over the χ² density."""
    from scipy.integrate import quad

    df, delta = 2 * n - 2, d * math.sqrt(n / 2)
    crit = sps.t.ppf(1 - alpha / 2, df)

    def integrand(v):
        s = crit * math.sqrt(v / df)
        return (sps.norm.cdf(delta - s) + sps.norm.cdf(-delta - s)) * sps.chi2.pdf(v, df)
    lo, hi = sps.chi2.ppf(1e-13, df), sps.chi2.isf(1e-13, df)  # all but 2e-13 of V's mass
    return quad(integrand, lo, hi, limit=200, epsabs=1e-10)[0]


@pytest.mark.parametrize("d", [0.35, 1.3])
def test_seeds_for_power_ttest_is_the_smallest_n(d):
    n = stats.seeds_for_power_ttest(d, 0.05, 0.8)
    assert _brute_power(d, n, 0.05) >= 0.8 - 1e-4
    assert _brute_power(d, n - 1, 0.05) < 0.8
    assert stats.seeds_for_power_ttest(0.0) is None


def test_seeds_for_power_proportions():
    # Fleiss's table (no continuity correction): p = 0.1 vs 0.3 needs 62 per group.
    assert stats.seeds_for_power_proportions(0.1, 0.3) == 62
    assert stats.seeds_for_power_proportions(0.3, 0.1) == 62
    assert stats.seeds_for_power_proportions(0.25, 0.25) is None

    def power(n, p1, p2):  # the same normal approximation, solved for power
        pbar = (p1 + p2) / 2
        za = sps.norm.ppf(0.975)
        z = (abs(p1 - p2) * math.sqrt(n) - za * math.sqrt(2 * pbar * (1 - pbar))) / \
            math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
        return sps.norm.cdf(z)
    n = stats.seeds_for_power_proportions(0.25, 0.35)
    assert power(n, 0.25, 0.35) >= 0.8 > power(n - 1, 0.25, 0.35)


def test_cohens_d_hand():
    a, b = np.array([1.0, 2.0, 3.0]), np.array([3.0, 5.0])
    sp = math.sqrt((2 * 1.0 + 1 * 2.0) / 3)
    assert stats.cohens_d(a, b) == pytest.approx((4.0 - 2.0) / sp)
    assert stats.cohens_d([1.0, 1.0], [2.0, 2.0]) == math.inf


# ------------------------------------------------------------------ names and settings

def test_agent_pairs_and_labels():
    agents = ["ddpg", "apf_ddpg", "td3", "apf_td3", "sac", "apf_other"]
    assert agent_pairs(agents) == [("ddpg", "apf_ddpg"), ("td3", "apf_td3")]
    assert agent_pairs(["apf_sac", "sac"]) == [("sac", "apf_sac")]
    assert [plots.agent_label(a) for a in ("ddpg", "apf_ddpg", "apf_td3", "sac")] == \
        ["DDPG", "APF-DDPG", "APF-TD3", "SAC"]


def test_report_settings_come_from_report_config():
    import dataclasses

    assert report_settings({}) == dataclasses.asdict(config_lib.ReportConfig())
    assert report_settings({"report": {"last_window": 7, "ci": None}})["last_window"] == 7
    with pytest.raises(config_lib.ConfigError, match="report.ttest_on"):
        report_settings({"report": {"ttest_on": "median"}})
    with pytest.raises(config_lib.ConfigError, match="report.power"):
        report_settings({"report": {"power": 1.0}})
    with pytest.raises(config_lib.ConfigError, match="report.primary_endpoint"):
        report_settings({"report": {"primary_endpoint": "auc"}})
    with pytest.raises(config_lib.ConfigError, match="report.success_threshold"):
        report_settings({"report": {"success_threshold": 1.5}})


def test_metrics_npz_holds_the_named_arrays(tmp_path):
    shape = (2, 3, 4)
    metrics = {k: np.ones(shape) for k in metric_names.NAMES}
    metrics["critic_loss"] = np.zeros(shape)  # the trainer's extras are not saved
    run_files.write_metrics(str(tmp_path), ["ddpg", "apf_ddpg"], metrics, 4, csv_too=False, seed_ids=[7, 8, 9])
    with np.load(tmp_path / "metrics.npz") as npz:
        assert npz.files == [metric_names.AGENTS, metric_names.SEED_IDS, *metric_names.NAMES]
        assert len(metric_names.NAMES) == 7
        assert npz[metric_names.SEED_IDS].tolist() == [7, 8, 9] and npz[metric_names.SEED_IDS].dtype == np.int32
        for k in metric_names.NAMES:
            assert npz[k].dtype == np.dtype(metric_names.dtype(k)) and npz[k].shape == shape


# ------------------------------------------------------------------ end to end, new statistics

def test_report_pair_statistics_end_to_end(synthetic_report):
    tmp_path, env_return, _, st = synthetic_report
    assert st["pairs"] == [["ddpg", "apf_ddpg"]]
    comp = st["comparisons"][0]
    assert comp["ttest"] == st["ttest"] and comp["paired_t"] == st["paired_t"]

    ref = sps.fisher_exact([[2, 1], [0, 3]])
    assert comp["fisher"]["p"] == pytest.approx(ref.pvalue)
    assert st["failures"]["rate"] == {"ddpg": pytest.approx(2 / 3), "apf_ddpg": 0.0}

    # 30 episodes < 500: the early AUC covers the whole run.
    assert st["windows"]["auc"] == {"configured": 500, "used": E}
    auc = env_return.mean(axis=-1)  # (agents, seeds)
    for i, a in enumerate(AGENTS):
        np.testing.assert_allclose(st["auc"][a]["early"]["per_seed"], auc[i])
        np.testing.assert_allclose(st["auc"][a]["all"]["per_seed"], auc[i])
    diff, lo, hi = stats.paired_bootstrap_ci(auc[0], auc[1], 300, 0.9, 0)
    assert comp["auc"]["early"]["difference"] == pytest.approx(diff)
    assert (comp["auc"]["all"]["ci_low"], comp["auc"]["all"]["ci_high"]) == \
        (pytest.approx(lo), pytest.approx(hi))
    assert diff > 0  # APF-DDPG learns on every seed

    curves = env_return.mean(axis=1)
    assert comp["ttest"]["n_eff_a"] == pytest.approx(stats.effective_sample_size(curves[0]))
    assert comp["ttest"]["n_eff_b"] == pytest.approx(stats.effective_sample_size(curves[1]))

    p = comp["power"]
    assert p["failures"]["seeds_per_agent"] == stats.seeds_for_power_proportions(2 / 3, 0.0)
    d = stats.cohens_d(auc[0], auc[1])
    assert p["auc_all"]["cohens_d"] == pytest.approx(d)
    assert p["auc_all"]["seeds_per_agent"] == stats.seeds_for_power_ttest(d)

    md = (tmp_path / "report.md").read_text()
    for needle in ("Fisher's exact test", "min(500, episodes)", "exploratory",
                   "seed index", "80% power", "noncentral t", "episodes 0–29"):
        assert needle in md, needle
    # the curves' effective sample sizes stay in stats.json only; IQM likewise. The curves
    # share their seeds' keys, so no Welch test of them is recomputed with n_eff
    assert "n_eff" not in md and "initial positive sequence" not in md and "IQM" not in md
    assert {"n_eff_a", "n_eff_b"} <= set(comp["ttest"]) and "p_n_eff" not in comp["ttest"]
    assert set(st["iqm"]) == set(AGENTS)


def test_report_generic_agents(tmp_path):
    """Six agents in config order: DDPG and TD3 pair with their APF variants, SAC
    alone; APF-SAC missing. The pairs' numbers equal a two-agent run of each pair."""
    rng = np.random.default_rng(12)
    agents = ["ddpg", "apf_ddpg", "td3", "apf_td3", "sac"]
    env = rng.normal(-30, 10, size=(5, 4, 12))
    np.savez(tmp_path / "metrics.npz", agents=np.array(agents), env_return=env)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"report": {"bootstrap_samples": 50}}))
    st = write_report(tmp_path)
    assert st["pairs"] == [["ddpg", "apf_ddpg"], ["td3", "apf_td3"]]
    assert set(st["iqm"]) == set(agents) and set(st["auc"]) == set(agents)

    settings = report_settings({"report": {"bootstrap_samples": 50}})
    alone = compute_stats(["td3", "apf_td3"], {"env_return": env[2:4]}, settings)
    assert alone["comparisons"][0] == st["comparisons"][1]
    md = (tmp_path / "report.md").read_text()
    # no success array: the primary and secondary endpoints say why they are missing
    assert not st["primary"]["available"] and not st["time_to_success"]["available"]
    assert st["primary"]["pairs"][0]["boschloo"] is None and st["log_rank"]["p"] is None
    assert "Unavailable: metrics.npz has no 'success' array." in md
    assert "APF-TD3" in md and "| SAC |" in md
    assert md.startswith("# APF-DDPG vs DDPG, APF-TD3 vs TD3, SAC: run report")
    assert "Comparison with the paper" in md  # the DDPG pair is the paper's
    assert "Comparison with the paper" not in render_markdown(alone, {}, [])


def test_report_cli_user_error(tmp_path, capsys):
    _synthetic_run(tmp_path)
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"report": {"last_window": 0}}))
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "report.last_window" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ endpoints end to end

def test_report_primary_and_secondary_endpoints(synthetic_report):
    """The synthetic run's success flags (return above -3): DDPG seeds 0 and 2 never
    succeed, seed 1 does; every APF-DDPG seed does. Every number is recomputed here
    from the arrays with scipy and the stats functions."""
    tmp_path, env_return, success, st = synthetic_report
    pr = st["primary"]
    assert pr["endpoint"] == "failure_success" and pr["metric"] == "success"
    assert pr["threshold"] == 0.5 and pr["window"] == LAST and pr["out_of"] == S
    assert pr["failed"] == {"ddpg": 2, "apf_ddpg": 0}
    assert pr["seeds"] == {"ddpg": [0, 2], "apf_ddpg": []}
    for i, a in enumerate(AGENTS):
        parts = stats.failure_anatomy(success[i].astype(float), 0.5, LAST, 5)
        assert st["never_learned"]["seeds"][a] == parts["never_learned"]
        assert st["collapsed"]["seeds"][a] == parts["collapsed"]
        assert st["never_learned"]["count"][a] + st["collapsed"]["count"][a] == pr["failed"][a]
    assert st["never_learned"]["seeds"]["ddpg"] == [0, 2]

    table = np.array([[2, 1], [0, 3]])
    test = pr["pairs"][0]
    assert test == st["comparisons"][0]["primary"]
    assert test["fisher"]["p"] == pytest.approx(sps.fisher_exact(table).pvalue)
    assert test["boschloo"]["p"] == pytest.approx(sps.boschloo_exact(table.T).pvalue)
    # paired by seed: DDPG alone fails seeds 0 and 2, neither agent fails seed 1
    assert pr["decided_by"] == test["decided_by"] == "mcnemar"
    mc = test["mcnemar"]
    assert (mc["a_only"], mc["b_only"], mc["both"], mc["neither"]) == (2, 0, 0, 1)
    assert mc["p"] == pytest.approx(sps.binomtest(2, 2, 0.5).pvalue)
    assert st["boschloo"] == st["comparisons"][0]["boschloo"] == test["boschloo"]
    d, lo, hi = stats.rate_difference_ci(2, S, 0, S, 0.9)
    assert test["rate_difference"]["difference"] == pytest.approx(-2 / 3)
    assert (test["rate_difference"]["ci_low"], test["rate_difference"]["ci_high"]) == \
        (pytest.approx(lo), pytest.approx(hi))

    # secondary: episodes to a 50% success rate over a full 5-episode window
    tts = st["time_to_success"]
    censored = []
    for i, a in enumerate(AGENTS):
        ma = np.array([[success[i, s, t - 4: t + 1].mean() for t in range(4, E)] for s in range(S)])
        hit = ma >= 0.5
        expect = [int(np.argmax(h)) + 5 if h.any() else E for h in hit]
        assert tts["agents"][a]["episodes"] == expect
        assert tts["agents"][a]["reached"] == hit.any(axis=1).tolist()
        censored.append(sps.CensoredData.right_censored(np.array(expect), ~hit.any(axis=1)))
    ref = sps.logrank(censored[0], censored[1])
    lr = st["log_rank"]
    assert lr == st["comparisons"][0]["log_rank"]
    assert lr["statistic"] == pytest.approx(ref.statistic) and lr["p"] == pytest.approx(ref.pvalue)
    assert lr["events"] == {"ddpg": 1, "apf_ddpg": 3} and lr["censored"] == {"ddpg": 2, "apf_ddpg": 0}
    assert lr["median_episodes"]["ddpg"] is None  # only 1 of 3 seeds gets there
    assert (tmp_path / "fig_time_to_success.png").stat().st_size > 0

    # the seeds that did not fail: DDPG's seed 1 alone, all of APF-DDPG's
    last = env_return[..., -LAST:].mean(axis=-1)
    nf = st["non_failed_return"]
    assert nf["ddpg"]["seeds"] == 1 and nf["ddpg"]["mean"] == pytest.approx(last[0, 1])
    assert nf["apf_ddpg"]["mean"] == pytest.approx(last[1].mean())
    assert nf["apf_ddpg"]["ci_low"] <= nf["apf_ddpg"]["mean"] <= nf["apf_ddpg"]["ci_high"]

    # the paired t-test on the per-seed AUC over all episodes; no Welch test of paired arms
    auc = env_return.mean(axis=-1)
    paired = st["comparisons"][0]["auc"]["all"]["paired_t"]
    ref_paired = sps.ttest_rel(auc[1], auc[0])
    assert paired["t"] == pytest.approx(ref_paired.statistic) and paired["p"] == pytest.approx(ref_paired.pvalue)
    assert paired["df"] == S - 1 and "welch" not in st["comparisons"][0]["auc"]["all"]

    power = st["power"]
    assert power == st["comparisons"][0]["power"]
    assert power["prespecified"]["seeds_per_agent"] == 69
    assert power["prespecified"]["rate_a"] == 0.3 and power["prespecified"]["rate_b"] == 0.1
    assert power["prespecified"]["power_at_run_seeds"] == \
        pytest.approx(stats.fisher_exact_power(0.3, 0.1, S))
    assert power["post_hoc_primary"]["seeds_per_agent"] == stats.seeds_for_power_fisher(2 / 3, 0.0)
    mc_power = power["prespecified"]["mcnemar"]
    assert mc_power["seeds_per_agent"] == 71 and mc_power["test"] == "mcnemar_exact_two_sided"
    assert mc_power["power_at_run_seeds"] == pytest.approx(stats.mcnemar_exact_power(0.3, 0.1, S))
    assert "post hoc" in power["failures"]["label"] and "post hoc" in power["auc_all"]["label"]

    md = (tmp_path / "report.md").read_text()
    order = [md.index(h) for h in ("## Primary endpoint", "## Secondary endpoint",
                                   "## Comparison with the paper", "## Area under",
                                   "## The paper's t-test", "## Seeds per agent")]
    assert order == sorted(order)
    for needle in ("Boschloo", "Newcombe", "never learned", "collapsed", "log-rank", "McNemar's exact test decides",
                   "| 2 / 0 / 0 / 1 |", "**71 seed pairs**",
                   "Kaplan–Meier", "**69 seeds per agent**", "Post hoc", "Pre-specified",
                   "(fig_time_to_success.png)", "no full window, do not count"):
        assert needle in md, needle
    assert md.count("(fig_time_to_success.png)") == 1

    lines = summary_lines(st)
    assert lines[0] == ("primary (success < 50% over the last 10): ddpg 2/3 failed, apf_ddpg 0/3; "
                        f"McNemar p = 0.5, Fisher p = {test['fisher']['p']:.2g}, "
                        f"Boschloo p = {test['boschloo']['p']:.2g} (McNemar's exact test decides)")
    assert lines[1].startswith("the paper's t-test (raw, per-episode): t = ")


def test_stats_and_report_name_seeds_by_id(tmp_path):
    """Seed lists in stats.json and report.md hold seed ids: from metrics.npz's
    ``seed_ids`` (here non-consecutive, as a pooling of 3 and 7-9 gives), or for a file
    without them from config.yaml's train.seed; per-seed lists follow ``seed_ids``."""
    _synthetic_run(tmp_path)  # DDPG's positions 0 and 2 fail
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["train"]["seed"] = 10
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    st = write_report(tmp_path)
    assert st["seed_ids"] == [10, 11, 12]
    for section in ("failures", "primary", "never_learned"):
        assert st[section]["seeds"] == {"ddpg": [10, 12], "apf_ddpg": []}, section
    assert "Failed seeds (seed ids): DDPG: [10, 12]" in (tmp_path / "report.md").read_text()
    with np.load(tmp_path / "metrics.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    np.savez(tmp_path / "metrics.npz", **arrays, seed_ids=np.array([3, 7, 9], np.int32))
    st = write_report(tmp_path)
    assert st["seed_ids"] == [3, 7, 9] and st["primary"]["seeds"]["ddpg"] == [3, 9]
    assert st["primary"]["failed"]["ddpg"] == 2 and len(st["final"]["ddpg"]["last_window_mean"]) == 3


def test_report_configuration_shows_the_agents_own_section(tmp_path):
    """report.md's configuration names the agent's own section and its values (a
    file holding every agent's section shows the one in use)."""
    _synthetic_run(tmp_path)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg.update(agent={"algorithm": "td3", "tau": 0.01}, ddpg={}, td3={"target_noise": 0.3, "policy_delay": 3},
               sac={"log_std_min": -5.0})
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    write_report(tmp_path)
    lines = (tmp_path / "report.md").read_text().splitlines()
    assert "- `td3`: `target_noise=0.3`, `policy_delay=3`" in lines
    assert not [line for line in lines if line.startswith(("- `sac`", "- `ddpg`"))]
    assert lines.index("- `td3`: `target_noise=0.3`, `policy_delay=3`") == lines.index(
        "- `agent`: `algorithm=td3`, `tau=0.01`") + 1


def test_report_primary_on_return_and_notes(tmp_path, capsys):
    """report.primary_endpoint = failure_return makes the return failures the primary
    ones; run_info.json's notes head report.md and are copied into stats.json."""
    _synthetic_run(tmp_path)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["report"]["primary_endpoint"] = "failure_return"
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    notes = ["Computed with an earlier collision model.", "A second caveat."]
    (tmp_path / "run_info.json").write_text(json.dumps({"episodes_done": E, "notes": notes}))
    assert main([str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("primary (return < -20 over the last 10): ddpg 2/3 failed, apf_ddpg 0/3")
    st = json.loads((tmp_path / "stats.json").read_text())
    assert st["notes"] == notes
    pr, fa = st["primary"], st["failures"]
    assert pr["metric"] == "env_return" and pr["threshold"] == THRESHOLD
    assert pr["seeds"] == fa["seeds"] and pr["failed"] == {a: fa[a] for a in AGENTS}
    assert pr["pairs"][0]["fisher"]["p"] == pytest.approx(st["comparisons"][0]["fisher"]["p"])
    md = (tmp_path / "report.md").read_text()
    assert md.startswith(f"> {notes[0]}\n\n> {notes[1]}\n\n# APF-DDPG vs DDPG")
    assert "## Primary endpoint: failed seeds by mean return over the last 10 episodes" in md
    assert "## Failed seeds by return" not in md  # the primary section is that one

    (tmp_path / "run_info.json").write_text(json.dumps({"notes": "not a list"}))
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "'notes' must be a list of strings" in err and len(err.strip().splitlines()) == 1


# ------------------------------------------------------------------ compaction work replay

def test_compaction_work_hand_count(tmp_path, capsys):
    """3 runs, episodes of lengths (3, 1, 2) and (1, 1, 4). Without compaction each
    loop step computes all 3 runs: 3·3 + 3·4 = 21 run-steps for 12 taken. With a
    sub-batch of 2 (fraction 0.5): 3+2+2 and 3+2+2+2, 16. With sub-batches 2 and 1:
    3+2+1 and 3+1+1+1, 12, the floor."""
    from apfjax.analysis import work

    length = np.array([[[3, 1], [1, 1], [2, 4]]])  # (agents=1, seeds=3, episodes=2)
    metrics = {k: np.zeros(length.shape) for k in metric_names.NAMES}
    metrics["length"] = length
    run_files.write_metrics(str(tmp_path), ["ddpg"], metrics, 2, csv_too=False,
                           seed_ids=range(metrics["env_return"].shape[1]))
    w = work.run_work(tmp_path, [(0.5,), (0.5, 0.25)])
    assert (w["runs"], w["episodes"]) == (3, 2)
    assert w["taken"] == pytest.approx(12 / 21)
    assert [s["sub_batches"] for s in w["schedules"]] == [[2], [2, 1]]
    assert [s["computed"] for s in w["schedules"]] == [pytest.approx(16 / 21), pytest.approx(12 / 21)]
    assert work.main([str(tmp_path), "--fractions", "0.5"]) == 0
    assert "computed 0.762" in capsys.readouterr().out
    assert work.main([str(tmp_path / "missing")]) == 2
    # per-run episodes, one chunk of both episodes: the runs take 4, 2 and 6 steps, so
    # the loop lasts 6 steps against 3 + 4 = 7 for the synchronous loop
    assert w["chunk_episodes"] == 2 and w["per_run_episodes"] == pytest.approx(6 / 7)
    # chunks of one episode: per-run episodes are the synchronous loop
    assert work.per_run_episodes_work(length[0], 1) == pytest.approx(1.0)


def test_per_run_episodes_work_against_a_step_by_step_model():
    """A per-run-episode loop simulated step by step: every run resets when its own
    episode ends; a chunk ends when every run has done its episodes."""
    from apfjax.analysis import work

    rng = np.random.default_rng(5)
    lengths = rng.integers(1, 9, size=(6, 10))
    for chunk in (1, 3, 10):
        loop_steps = 0
        for start in range(0, 10, chunk):
            todo = [list(lengths[r, start:start + chunk]) for r in range(6)]
            left = [t.pop(0) for t in todo]
            while any(x > 0 for x in left):
                loop_steps += 1
                for r in range(6):
                    if left[r] > 0:
                        left[r] -= 1
                        if left[r] == 0 and todo[r]:
                            left[r] = todo[r].pop(0)
        assert work.per_run_episodes_work(lengths, chunk) == pytest.approx(loop_steps / lengths.max(axis=0).sum())


# ------------------------------------------------------------------ pairing by seed id, pooled parts

# the seed ids each agent fails (success 0 over the last window), the others succeed every episode
FAILS_BY_ID = {"ddpg": {0, 3, 4}, "apf_ddpg": {3, 5}}


def _part(path, first: int, seeds: int) -> None:
    """A finished 6-episode run of seed ids first .. first + seeds - 1, failing as FAILS_BY_ID."""
    import os

    cfg = config_lib.load(os.path.join(os.path.dirname(__file__), "..", "configs", "smoke.yaml"),
                          {"train.seed": first, "train.seeds": seeds, "train.episodes": 6,
                           "train.chunk_episodes": 6, "report.last_window": 3, "report.smooth_window": 3,
                           "report.bootstrap_samples": 50})
    shape = (2, seeds, 6)
    ids = list(range(first, first + seeds))
    success = np.array([[[i not in FAILS_BY_ID[a]] * 6 for i in ids] for a in cfg.agents])
    arrays = {k: np.zeros(shape) for k in metric_names.NAMES}
    arrays.update(success=success, env_return=np.where(success, -3.0, -50.0), length=np.full(shape, 5))
    path.mkdir()
    run_files.write_metrics(str(path), list(cfg.agents), arrays, 6, csv_too=False, seed_ids=ids)
    (path / "config.yaml").write_text(config_lib.dump(cfg))


def test_pooled_parts_pair_their_seeds_by_id(tmp_path):
    """Parts pooled in reverse order (seed ids 3, 4, 5, 0, 1, 2 on the pooled axis) give the
    paired table of the seed ids: DDPG alone fails 0 and 4, APF-DDPG alone 5, both 3,
    neither 1 and 2; the unsplit run of the same seeds gives the same McNemar test."""
    from apfjax.host import pooling

    _part(tmp_path / "first", 0, 3)
    _part(tmp_path / "second", 3, 3)
    _part(tmp_path / "whole", 0, 6)
    st = pooling.pool([str(tmp_path / "second"), str(tmp_path / "first")], str(tmp_path / "pooled"),
                      ["test"], csv=False)
    assert st["seed_ids"] == [3, 4, 5, 0, 1, 2]
    assert st["primary"]["seeds"] == {a: sorted(f, key=st["seed_ids"].index) for a, f in FAILS_BY_ID.items()}
    mc = st["primary"]["pairs"][0]["mcnemar"]
    assert (mc["a_only"], mc["b_only"], mc["both"], mc["neither"]) == (2, 1, 1, 2)
    assert mc["p"] == pytest.approx(sps.binomtest(2, 3, 0.5).pvalue) and mc["pairing"] == "seed_id"
    assert st["primary"]["decided_by"] == "mcnemar"
    whole = write_report(tmp_path / "whole")
    assert whole["seed_ids"] == [0, 1, 2, 3, 4, 5]
    assert whole["primary"]["pairs"][0]["mcnemar"] == mc


def test_pooling_refuses_parts_whose_agents_differ(tmp_path):
    """Agent i of each part is one arm of the pairs: a part listing its agents in another
    order is refused in one line, before anything is written."""
    from apfjax.errors import UserError
    from apfjax.host import pooling

    _part(tmp_path / "first", 0, 3)
    _part(tmp_path / "second", 3, 3)
    with np.load(tmp_path / "second" / "metrics.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[metric_names.AGENTS] = arrays[metric_names.AGENTS][::-1]
    np.savez(tmp_path / "second" / "metrics.npz", **arrays)
    with pytest.raises(UserError, match=r"lists the agents \['apf_ddpg', 'ddpg'\].*allowed: parts with the same "
                                        "agents in the same order") as err:
        pooling.pool([str(tmp_path / "first"), str(tmp_path / "second")], str(tmp_path / "pooled"), ["test"])
    assert "\n" not in str(err.value) and not (tmp_path / "pooled").exists()


def test_a_report_refuses_a_seed_axis_that_repeats_an_id(tmp_path, capsys):
    """Pairing by seed id needs each id once: a metrics.npz that repeats one is refused in
    one line, and nothing is written."""
    _part(tmp_path / "run", 0, 3)
    with np.load(tmp_path / "run" / "metrics.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays[metric_names.SEED_IDS] = np.array([0, 1, 1], np.int32)
    np.savez(tmp_path / "run" / "metrics.npz", **arrays)
    assert main([str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "seed id" in err and "allowed" in err, err
    assert not (tmp_path / "run" / "stats.json").exists()


def test_report_primary_test_fisher_lets_fishers_test_decide(tmp_path):
    """report.primary_test = fisher: Fisher's test decides; McNemar's stays beside it."""
    _synthetic_run(tmp_path)
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    cfg["report"]["primary_test"] = "fisher"
    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    st = write_report(tmp_path)
    test = st["primary"]["pairs"][0]
    assert st["primary"]["decided_by"] == test["decided_by"] == "fisher"
    assert test["mcnemar"]["p"] == pytest.approx(0.5) and test["fisher"]["p"] == pytest.approx(0.4)
    md = (tmp_path / "report.md").read_text()
    assert "Fisher's exact test decides (`report.primary_test` = `fisher`)" in md
    assert "no detectable difference (Fisher's exact test, α = 0.05; McNemar's exact test and" in md
    assert summary_lines(st)[0].endswith("(Fisher's exact test decides)")
