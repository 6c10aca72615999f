"""Statistics of ``evaluate``: greedy episodes (no exploration noise) of a run's
policies, for the table it prints and ``evaluate.json`` (no jax).

Input per evaluated run (agent, seed): its N episodes' env return, success (bool),
final tip-goal distance (m) and length (steps).

Per run: the mean return over its episodes; the success rate k/N with its Wilson
score interval; the mean final distance with a percentile bootstrap over its
episodes (no interval for N = 1).

Per agent, over its evaluated seeds (the seed is the unit, as in the report's greedy
evaluation): the means over seeds of each seed's mean return, success rate and mean
final distance. The success rate's interval is the Wilson interval of the seeds that
reached the goal when each seed ran one episode (one Bernoulli draw per seed), else a
bootstrap over seeds of their rates (a seed's episodes share its policy, so they are
not independent draws of the agent); the final distance's is a bootstrap over seeds.
Bootstraps use the run's ``report.bootstrap_samples``, ``report.ci`` and ``report.seed``.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from . import stats

EPISODE_ARRAYS = ("env_return", "success", "final_distance", "length")


def _interval(mean: float, lo: float | None, hi: float | None, method: str | None) -> dict:
    return {"mean": mean, "ci_low": lo, "ci_high": hi, "interval": method}


def run_entry(episodes: Mapping[str, np.ndarray], settings: Mapping) -> dict:
    """One run's statistics from its (N,) episode arrays (``EPISODE_ARRAYS``)."""
    ret = stats.check_finite("env_return", episodes["env_return"])
    dist = stats.check_finite("final_distance", episodes["final_distance"])
    success = np.asarray(episodes["success"], bool)
    n, k = success.size, int(success.sum())
    rate, lo, hi = stats.wilson_interval(k, n, settings["ci"])
    if n > 1:
        d = stats.mean_bootstrap_ci(dist, settings["bootstrap_samples"], settings["ci"], settings["seed"])
        distance = _interval(*d, "bootstrap over episodes")
    else:
        distance = _interval(float(dist.mean()), None, None, None)
    return {
        "episodes": n,
        "mean_return": float(ret.mean()),
        "successes": k,
        "success_rate": _interval(rate, lo, hi, "wilson over episodes"),
        "final_distance": distance,
        "per_episode": {
            "env_return": ret.tolist(), "success": success.tolist(), "final_distance": dist.tolist(),
            "length": np.asarray(episodes["length"]).astype(int).tolist(),
        },
    }


def agent_entry(runs: Sequence[dict], settings: Mapping) -> dict:
    """An agent's statistics over its runs (``run_entry`` outputs, one per seed)."""
    rates = np.array([r["success_rate"]["mean"] for r in runs])
    dists = np.array([r["final_distance"]["mean"] for r in runs])
    boot = (settings["bootstrap_samples"], settings["ci"], settings["seed"])
    if all(r["episodes"] == 1 for r in runs):
        success = _interval(*stats.wilson_interval(sum(r["successes"] for r in runs), len(runs), settings["ci"]),
                            "wilson over seeds")
    else:
        success = _interval(*stats.mean_bootstrap_ci(rates, *boot), "bootstrap over seeds")
    distance = _interval(*stats.mean_bootstrap_ci(dists, *boot), "bootstrap over seeds")
    return {
        "seeds": len(runs),
        "mean_return": float(np.mean([r["mean_return"] for r in runs])),
        "seeds_at_goal_every_episode": int((rates == 1.0).sum()),
        "success_rate": success,
        "final_distance": distance,
    }


def evaluation(agents: Sequence[str], seeds: Sequence[int], episodes: Mapping[str, np.ndarray],
               settings: Mapping, context: Mapping) -> dict:
    """evaluate.json: ``context`` (what was evaluated, how) plus per run and per agent
    statistics. ``episodes``: ``EPISODE_ARRAYS`` shaped (len(agents), len(seeds), N),
    seeds as shown to the user."""
    out = dict(context)
    out.update(ci=settings["ci"], bootstrap_samples=settings["bootstrap_samples"], runs=[], agents={})
    for a, agent in enumerate(agents):
        runs = []
        for s, seed in enumerate(seeds):
            entry = run_entry({k: np.asarray(episodes[k])[a, s] for k in EPISODE_ARRAYS}, settings)
            runs.append(entry)
            out["runs"].append({"agent": agent, "seed": int(seed), **entry})
        out["agents"][agent] = agent_entry(runs, settings)
    return out


def _pct(x: float) -> str:
    return f"{100 * x:.0f}%"


def _ci(entry: Mapping, fmt) -> str:
    if entry["ci_low"] is None:
        return ""
    return f" [{fmt(entry['ci_low'])}, {fmt(entry['ci_high'])}]"


def table_lines(ev: Mapping) -> list[str]:
    """The table ``evaluate`` prints: one row per run, then one per agent over its
    seeds when several were evaluated."""
    ci = f"{ev['ci']:.0%} CI"
    rows = [("agent", "seed", "episodes", "mean return", f"success ({ci})", f"final distance, m ({ci})")]
    for r in ev["runs"]:
        sr, fd = r["success_rate"], r["final_distance"]
        rows.append((r["agent"], str(r["seed"]), str(r["episodes"]), f"{r['mean_return']:.2f}",
                     f"{r['successes']}/{r['episodes']} ({_pct(sr['mean'])}){_ci(sr, _pct)}",
                     f"{fd['mean']:.3f}{_ci(fd, lambda x: f'{x:.3f}')}"))
    for agent, e in ev["agents"].items():
        if e["seeds"] < 2:
            continue
        sr, fd = e["success_rate"], e["final_distance"]
        rows.append((agent, "all", f"{e['seeds']} seeds", f"{e['mean_return']:.2f}",
                     f"{_pct(sr['mean'])}{_ci(sr, _pct)} ({sr['interval']})",
                     f"{fd['mean']:.3f}{_ci(fd, lambda x: f'{x:.3f}')}"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    right = {1, 2, 3}
    return ["  ".join(c.rjust(w) if i in right else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths))).rstrip()
            for row in rows]
