"""Tests for apfjax.analysis: statistics against hand computations and scipy,
plus one end-to-end report on a synthetic run directory."""
import json
import math

import numpy as np
import pytest
import yaml
from scipy import stats as sps

from apfjax.analysis import stats
from apfjax.analysis.report import main, write_report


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


def test_welch_matches_scipy():
    a = np.array([-60.0, -55.0, -20.0, -5.0, -4.0])
    b = np.array([-4.0, -3.5, -3.0, -30.0])
    got = stats.welch_ttest(a, b)
    ref = sps.ttest_ind(a, b, equal_var=False)
    assert got["t"] == pytest.approx(ref.statistic, rel=1e-12)
    assert got["p"] == pytest.approx(ref.pvalue, rel=1e-12)


def test_ttests_need_two_values():
    with pytest.raises(ValueError):
        stats.welch_ttest([1.0], [1.0, 2.0])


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


def test_write_report_end_to_end(tmp_path):
    env_return, success = _synthetic_run(tmp_path)
    st = write_report(tmp_path)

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
    ref_w = sps.ttest_ind(last[0], last[1], equal_var=False)
    assert on_disk["welch"]["t"] == pytest.approx(ref_w.statistic, rel=1e-9)
    assert on_disk["welch"]["on"] == "last_window_mean"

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
    assert "Welch's test takes the seeds as the samples" in md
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
    assert st1["ttest"]["t"] is None and st1["welch"]["p"] is None
    text = (one / "stats.json").read_text()
    assert "NaN" not in text
    md = (one / "report.md").read_text()
    assert "unavailable" in md and "needs exactly 2 agents" in md
    assert (one / "fig_returns.png").stat().st_size > 0
