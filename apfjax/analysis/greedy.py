"""The greedy evaluation of a run's final policies: statistics for stats.json and the
lines of report.md.

Input: metrics.npz's ``greedy_success`` (agents, seeds, goals) bool, whether the
greedy episode (no exploration noise) towards each fixed goal ended at the goal, and
``greedy_final_distance`` (agents, seeds, goals), the tip-goal distance after its last
step in m (written by the runner, see ``apfjax.policies.rollout.evaluate_agents``).

The seed is the unit: each seed gets its success rate over the goals and its mean
final distance; an agent gets the mean of those over its seeds. Towards one goal a
seed's success is 0 or 1, so the agent's rate is a proportion over seeds, with the
Wilson score interval (as ``evaluate`` gives it); over several goals the rate is a
mean of per-seed fractions, with a percentile bootstrap that resamples seeds (not
seeds × goals: the goals of one seed share its policy), as is the final distance. A
pair (X, APF-X) gets the mean over seed indices of APF-X − X, seed i of both agents
paired as in the AUC comparison.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from apfjax.metric_names import GREEDY

from . import plots, stats

__all__ = ["check_arrays", "greedy_stats", "greedy_lines"]


def check_arrays(metrics: Mapping[str, np.ndarray], shape: tuple) -> None:
    """Raise ValueError unless the greedy arrays in ``metrics`` are both present or both
    absent, shaped (agents, seeds, goals >= 1) with the (agents, seeds) of ``shape``
    (env_return's), and finite."""
    present = [k for k in GREEDY if k in metrics]
    if not present:
        return
    if len(present) != len(GREEDY):
        missing = next(k for k in GREEDY if k not in metrics)
        raise ValueError(f"metrics.npz has {present[0]!r} but not {missing!r}")
    first = metrics[GREEDY[0]].shape
    for key in GREEDY:
        arr = metrics[key]
        if arr.ndim != 3 or arr.shape[:2] != tuple(shape[:2]) or arr.shape[2] < 1 or arr.shape != first:
            raise ValueError(f"metrics.npz:{key} has shape {arr.shape}, expected "
                             f"(agents={shape[0]}, seeds={shape[1]}, goals>=1) like {GREEDY[0]} {first}")
        stats.check_finite(f"metrics.npz:{key}", arr)


def _mean_ci(per_seed: np.ndarray, settings: Mapping) -> dict:
    """Mean over seeds with the report's seed bootstrap."""
    mean, lo, hi = stats.mean_bootstrap_ci(per_seed, settings["bootstrap_samples"], settings["ci"], settings["seed"])
    return {"mean": mean, "ci_low": lo, "ci_high": hi, "interval": "bootstrap over seeds"}


def _success_ci(rate: np.ndarray, n_goals: int, settings: Mapping) -> dict:
    """An agent's greedy success rate over its seeds (rate: (seeds,) per-seed rates):
    with one goal a proportion over seeds with its Wilson interval, else _mean_ci."""
    if n_goals > 1:
        return _mean_ci(rate, settings)
    mean, lo, hi = stats.wilson_interval(int(rate.sum()), rate.size, settings["ci"])
    return {"mean": mean, "ci_low": lo, "ci_high": hi, "interval": "wilson over seeds"}


def greedy_stats(agents: Sequence[str], metrics: Mapping[str, np.ndarray], pairs: Sequence[tuple[str, str]],
                 settings: Mapping) -> dict:
    """stats.json's ``greedy`` section from the greedy arrays (see the module doc).

    Per agent: ``success_rate_per_seed`` and ``final_distance_per_seed`` (seeds,),
    ``success_rate`` and ``final_distance`` (the means over seeds with ``ci_low`` /
    ``ci_high`` and the ``interval`` method: Wilson over seeds for one goal's success
    rate, else a bootstrap over seeds), and ``seeds_all_goals`` / ``seeds_no_goal``, the seeds whose policy
    reached every goal / none. Per pair in ``comparisons``: the paired differences
    APF-X − X of both, with their intervals."""
    success = np.asarray(metrics["greedy_success"], np.float64)
    distance = stats.check_finite("metrics.npz:greedy_final_distance", metrics["greedy_final_distance"])
    n_seeds, n_goals = success.shape[1:]
    rate = success.mean(axis=2)  # (agents, seeds)
    dist = distance.mean(axis=2)
    out: dict = {
        "goals": n_goals,
        "seeds": n_seeds,
        "definition": ("one greedy episode (no exploration noise) of each seed's final policy per fixed goal; "
                       "a seed's success rate is the fraction of goals its episode ends at, its final "
                       "distance the mean tip-goal distance after the episodes' last steps (m); intervals: "
                       + ("Wilson over seeds for the success rate (one goal: each seed reached it or not), "
                          if n_goals == 1 else "") + "percentile bootstrap over seeds"
                       + (" for the final distance" if n_goals == 1 else "")),
        "ci": settings["ci"],
        "samples": settings["bootstrap_samples"],
        "agents": {},
    }
    for i, a in enumerate(agents):
        out["agents"][a] = {
            "success_rate_per_seed": rate[i].tolist(),
            "final_distance_per_seed": dist[i].tolist(),
            "success_rate": _success_ci(rate[i], n_goals, settings),
            "final_distance": _mean_ci(dist[i], settings),
            "seeds_all_goals": int((rate[i] == 1.0).sum()),
            "seeds_no_goal": int((rate[i] == 0.0).sum()),
        }
    out["comparisons"] = []
    for a, b in pairs:
        ia, ib = list(agents).index(a), list(agents).index(b)
        entry = {"a": a, "b": b, "pairing": "seed_index"}
        for key, per_seed in (("success_rate", rate), ("final_distance", dist)):
            diff, lo, hi = stats.paired_bootstrap_ci(per_seed[ia], per_seed[ib], settings["bootstrap_samples"],
                                                     settings["ci"], settings["seed"])
            entry[key] = {"difference": diff, "ci_low": lo, "ci_high": hi}
        out["comparisons"].append(entry)
    return out


def _interval(entry: Mapping, spec: str, scale: float = 1.0, unit: str = "") -> str:
    """'[lo, hi]' of a stats entry, each times ``scale`` in format ``spec``, with ``unit``."""
    lo, hi = entry["ci_low"], entry["ci_high"]
    if lo is None or hi is None:
        return "[unavailable]"
    return f"[{format(lo * scale, spec)}{unit}, {format(hi * scale, spec)}{unit}]"


def greedy_lines(st: Mapping) -> list[str]:
    """report.md's lines on the greedy evaluation (``st``: compute_stats() output);
    none when the run has no greedy arrays (an unfinished or older run)."""
    g = st.get("greedy")
    if not g:
        return []
    label, ci = plots.agent_label, f"{g['ci']:.0%}"
    n_goals, n_seeds = g["goals"], g["seeds"]
    goals = ("the fixed goal" if n_goals == 1 else
             f"each of {n_goals} goals drawn once from the goal box (the same for every seed and run)")
    md = ["## Greedy evaluation of the final policies", "",
          f"Each seed's final policy, without exploration noise, runs one episode towards {goals}. "
          "The training episodes' success rates include exploration noise; these do not. "
          + (f"The success rate is a proportion over seeds, with its {ci} Wilson interval; the final "
             f"distance a mean over seeds, with a {ci} seed-bootstrap interval." if n_goals == 1 else
             f"Means over seeds with {ci} seed-bootstrap intervals."), ""]
    if n_goals == 1:
        md += ["| Agent | Seeds at the goal | Final distance, m (mean over seeds) |", "|---|---|---|"]
    else:
        md += ["| Agent | Goals reached (mean over seeds) | Seeds reaching every goal / none | "
               "Final distance, m (mean over seeds) |", "|---|---|---|---|"]
    for a in st["agents"]:
        e = g["agents"][a]
        sr, fd = e["success_rate"], e["final_distance"]
        dist = f"{fd['mean']:.3f} {_interval(fd, '.3f')}"
        if n_goals == 1:
            md.append(f"| {label(a)} | {e['seeds_all_goals']}/{n_seeds} ({sr['mean']:.0%} "
                      f"{_interval(sr, '.0f', 100, '%')}) | {dist} |")
        else:
            md.append(f"| {label(a)} | {sr['mean']:.1%} {_interval(sr, '.1f', 100, '%')} | "
                      f"{e['seeds_all_goals']} / {e['seeds_no_goal']} of {n_seeds} | {dist} |")
    for c in g["comparisons"]:
        s, d = c["success_rate"], c["final_distance"]
        md += ["", f"{label(c['b'])} − {label(c['a'])}, paired by seed: success rate "
               f"{100 * s['difference']:+.1f} points {_interval(s, '+.1f', 100)}, final distance "
               f"{d['difference']:+.3f} m {_interval(d, '+.3f')}."]
    return md + [""]
