"""The report's pre-registered endpoints, as JSON-ready dicts for stats.json.

Primary: a seed fails when its rate over the last ``report.last_window`` episodes is
below a threshold: the success rate below ``report.success_threshold``
(``failure_success``, the default) or the mean environment return below
``report.failure_threshold`` (``failure_return``). Both agents of a seed start from the
same key, so X and APF-X are paired by seed id: the exact McNemar test on the seed
pairs decides (``report.primary_test: mcnemar``, the default; ``fisher`` lets Fisher's
test decide), and Fisher's and Boschloo's exact tests, which take the arms as
independent samples, stand beside it as secondary tests. Its failures split into seeds
that never reached the threshold and seeds that reached it and fell back (the failure
anatomy).

Secondary: the episodes until a seed's success rate over a full
``report.smooth_window`` first reaches ``report.success_threshold``, right-censored
at the end of the run, compared with the log-rank test; Kaplan–Meier medians.

Seed planning: the seeds per agent at which Fisher's exact test reaches
``report.power`` for the paper's failure rates (pre-specified) and for the observed
ones (post hoc), by exact enumeration; for the pre-specified rates also McNemar's
test, enumerated exactly under independent arms (a lower bound for paired arms).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from . import stats
from .markdown import PAPER

__all__ = [
    "PRESPECIFIED_RATES",
    "EXACT_POWER_MAX_SEEDS",
    "primary_failures",
    "non_failed_return",
    "time_to_success",
    "primary_pair",
    "log_rank_pair",
    "mcnemar_power_entry",
    "fisher_power_entries",
]

# The paper's failure rates, DDPG 6/20 and APF-DDPG 2/20: the effect the seed count is planned for.
PRESPECIFIED_RATES = tuple(PAPER["failures"][a] / PAPER["seeds"] for a in PAPER["pair"])
# Exact Fisher power is searched up to this many seeds per agent (1-2 s on one CPU core the
# first time in a process; the p-value tables are cached).
EXACT_POWER_MAX_SEEDS = 200


def _endpoint(settings: Mapping, metrics: Mapping[str, np.ndarray]):
    """(per-episode values (agents, seeds, episodes) or None, threshold, metric, wording)."""
    if settings["primary_endpoint"] == "failure_success":
        return metrics.get("success"), settings["success_threshold"], "success", "success rate"
    return (metrics["env_return"], settings["failure_threshold"], "env_return",
            "mean environment return")


def primary_failures(agents: Sequence[str], metrics: Mapping[str, np.ndarray],
                     settings: Mapping, last_window: int,
                     smooth_window: int) -> tuple[dict, dict, dict]:
    """The primary endpoint's failures and their anatomy, per agent.

    metrics: (agents, seeds, episodes) arrays; the windows are the used (clipped) ones.
    Returns (primary, never_learned, collapsed); never_learned and collapsed partition
    the primary failures of each agent. Without the endpoint's array (a run without
    ``success``), every count is absent and each dict says why in ``note``.
    """
    values, threshold, metric, wording = _endpoint(settings, metrics)
    n_seeds = metrics["env_return"].shape[1]
    primary: dict[str, Any] = {
        "endpoint": settings["primary_endpoint"],
        "decided_by": settings["primary_test"],
        "pairing": "seed_id",
        "definition": (f"a seed fails when its {wording} over its last {last_window} "
                       f"episodes is strictly below {threshold:g} (training episodes, "
                       "with exploration noise)"),
        "metric": metric, "threshold": threshold, "window": last_window, "out_of": n_seeds,
        "available": values is not None, "failed": {}, "rate": {}, "seeds": {}, "pairs": [],
    }
    window = f"its {wording} over a full window of {smooth_window} episodes"
    never = {"definition": f"a primary failure whose {window} never reached {threshold:g}",
             "window": smooth_window, "count": {}, "seeds": {}}
    collapsed = {"definition": f"a primary failure whose {window} reached {threshold:g} at some "
                 f"episode, and whose last-{last_window} value is below it",
                 "window": smooth_window, "count": {}, "seeds": {}}
    if values is None:
        note = f"metrics.npz has no {metric!r} array"
        for d in (primary, never, collapsed):
            d["note"] = note
        return primary, never, collapsed
    for i, a in enumerate(agents):
        parts = stats.failure_anatomy(values[i].astype(np.float64), threshold,
                                      last_window, smooth_window)
        primary["failed"][a] = len(parts["failed"])
        primary["rate"][a] = len(parts["failed"]) / n_seeds
        primary["seeds"][a] = parts["failed"]
        never["count"][a], never["seeds"][a] = len(parts["never_learned"]), parts["never_learned"]
        collapsed["count"][a], collapsed["seeds"][a] = len(parts["collapsed"]), parts["collapsed"]
    return primary, never, collapsed


def non_failed_return(agents: Sequence[str], last: Mapping[str, np.ndarray],
                      primary: Mapping, settings: Mapping) -> dict:
    """Mean last-window return of each agent's seeds that did not fail the primary
    endpoint, with a percentile-bootstrap CI over those seeds (report.seed).

    last: agent -> (seeds,) last-window mean returns.
    """
    out: dict[str, Any] = {}
    for a in agents:
        entry: dict[str, Any] = {"mean": None, "ci_low": None, "ci_high": None,
                                 "ci": settings["ci"], "samples": settings["bootstrap_samples"],
                                 "on": "last_window_mean", "seeds": 0}
        if not primary["available"]:
            entry["note"] = primary["note"]
        else:
            kept = np.setdiff1d(np.arange(last[a].size), primary["seeds"][a])
            entry["seeds"] = int(kept.size)
            if kept.size == 0:
                entry["note"] = "every seed failed"
            else:
                entry["mean"], entry["ci_low"], entry["ci_high"] = stats.mean_bootstrap_ci(
                    last[a][kept], settings["bootstrap_samples"], settings["ci"],
                    settings["seed"])
        out[a] = entry
    return out


def time_to_success(agents: Sequence[str], metrics: Mapping[str, np.ndarray],
                    settings: Mapping, smooth_window: int) -> dict:
    """The secondary endpoint's per-seed times, per agent (first_reach on ``success``)."""
    thr = settings["success_threshold"]
    n_eps = metrics["env_return"].shape[-1]
    out: dict[str, Any] = {
        "definition": (f"episodes until a seed's success rate over a full window of "
                       f"{smooth_window} episodes first reaches {thr:g} (the episode that "
                       "closes that window); seeds that never reach it are right-censored "
                       f"at {n_eps}"),
        "threshold": thr, "window": smooth_window, "censored_at": n_eps,
        "available": "success" in metrics, "agents": {},
    }
    if "success" not in metrics:
        out["note"] = "metrics.npz has no 'success' array"
        return out
    for i, a in enumerate(agents):
        episodes, reached = stats.first_reach(metrics["success"][i].astype(np.float64),
                                              smooth_window, thr)
        out["agents"][a] = {
            "episodes": episodes.tolist(), "reached": reached.tolist(),
            "events": int(reached.sum()), "censored": int((~reached).sum()),
            "median_episodes": stats.kaplan_meier_median(episodes, reached),
        }
    return out


def primary_pair(a: str, b: str, primary: Mapping, ci: float, seed_ids: Sequence[int]) -> dict:
    """The tests of one pair's primary failures: McNemar's exact test on the seeds
    paired by id (``mcnemar``: its p and the four cells, a_only = seeds where ``a``
    failed and ``b`` did not), Fisher's and Boschloo's, and the difference of the
    failure rates (b - a) with Newcombe's interval; ``decided_by`` names the test that
    decides. ``primary["seeds"]``: failing positions on the seed axis, whose ids are
    ``seed_ids`` (both agents share the axis of one metrics.npz)."""
    out: dict[str, Any] = {"a": a, "b": b, "endpoint": primary["endpoint"],
                           "decided_by": primary["decided_by"]}
    if not primary["available"]:
        return {**out, "mcnemar": None, "fisher": None, "boschloo": None, "rate_difference": None,
                "note": primary["note"]}
    n = primary["out_of"]
    fa, fb = primary["failed"][a], primary["failed"][b]
    d, lo, hi = stats.rate_difference_ci(fa, n, fb, n, ci)
    failed_ids = {x: [int(seed_ids[i]) for i in primary["seeds"][x]] for x in (a, b)}
    cells = stats.paired_outcomes(seed_ids, failed_ids[a], seed_ids, failed_ids[b])
    out.update(
        mcnemar={**stats.mcnemar_exact(**cells), "alternative": "two-sided", "pairing": "seed_id",
                 "a": a, "b": b},
        fisher={**stats.fisher_failures(fa, n, fb, n), "alternative": "two-sided", "a": a, "b": b},
        boschloo={**stats.boschloo_failures(fa, n, fb, n), "alternative": "two-sided",
                  "a": a, "b": b},
        rate_difference={"difference": d, "ci_low": lo, "ci_high": hi, "ci": ci,
                         "method": "newcombe_hybrid_score"},
    )
    return out


def log_rank_pair(a: str, b: str, tts: Mapping) -> dict:
    """The log-rank test of one pair's times to success (time_to_success output)."""
    out: dict[str, Any] = {"a": a, "b": b, "statistic": None, "chi2": None, "p": None,
                           "statistic_sign": "negative when the second agent reaches it sooner"}
    if not tts["available"]:
        return {**out, "note": tts["note"]}
    ta, tb = tts["agents"][a], tts["agents"][b]
    out.update(stats.log_rank(ta["episodes"], ta["reached"], tb["episodes"], tb["reached"]))
    for key in ("events", "censored", "median_episodes"):
        out[key] = {a: ta[key], b: tb[key]}
    if out["p"] is None:
        out["note"] = "no seed of either agent reached the threshold"
    return out


def _power_entry(fields: dict, seeds_for, power_at, rate_a: float, rate_b: float, alpha: float, power: float,
                 run_seeds: int) -> dict:
    """One exact power entry: the test's own ``fields`` first, then the seeds
    ``seeds_for`` finds for ``power`` at ``alpha`` (None beyond EXACT_POWER_MAX_SEEDS)
    and ``power_at`` there and at ``run_seeds``."""
    n = seeds_for(rate_a, rate_b, alpha, power, EXACT_POWER_MAX_SEEDS)
    entry: dict[str, Any] = {
        **fields, "searched_up_to": EXACT_POWER_MAX_SEEDS, "seeds_per_agent": n,
        "power_at_seeds_per_agent": None if n is None else power_at(rate_a, rate_b, n, alpha),
        "run_seeds": run_seeds, "power_at_run_seeds": power_at(rate_a, rate_b, run_seeds, alpha),
    }
    if n is None:
        entry["note"] = ("equal failure rates: the effect is zero" if rate_a == rate_b else
                         f"more than {EXACT_POWER_MAX_SEEDS} seeds per agent")
    return entry


def _exact_entry(rate_a: float, rate_b: float, settings: Mapping, run_seeds: int) -> dict:
    fields = {"rate_a": rate_a, "rate_b": rate_b, "test": "fisher_exact_two_sided", "method": "exact_enumeration"}
    return _power_entry(fields, stats.seeds_for_power_fisher, stats.fisher_exact_power, rate_a, rate_b,
                        settings["alpha"], settings["power"], run_seeds)


def mcnemar_power_entry(rate_a: float, rate_b: float, alpha: float, power: float, run_seeds: int) -> dict:
    """McNemar's exact power for failure rates ``rate_a`` / ``rate_b``: the seed pairs
    that reach ``power`` at level ``alpha`` and the power at ``run_seeds`` pairs, by
    exact enumeration under independent arms (a lower bound, see
    stats.mcnemar_exact_power)."""
    fields = {"test": "mcnemar_exact_two_sided", "alpha": alpha, "method": "exact_enumeration_under_independence",
              "bound": "lower: common keys correlate the arms positively, which can only raise it"}
    return _power_entry(fields, stats.seeds_for_power_mcnemar, stats.mcnemar_exact_power, rate_a, rate_b, alpha,
                        power, run_seeds)


def fisher_power_entries(a: str, b: str, primary: Mapping, settings: Mapping,
                         run_seeds: int) -> dict:
    """Exact power entries of one pair's ``power`` section: ``prespecified`` (the
    paper's failure rates, fixed before the run: Fisher's test, and McNemar's in its
    ``mcnemar`` entry) and ``post_hoc_primary`` (this run's primary failure rates,
    Fisher's test)."""
    pre = {"label": f"pre-specified: the paper's failure rates, {PAPER['failures'][PAPER['pair'][0]]}"
                    f"/{PAPER['seeds']} vs {PAPER['failures'][PAPER['pair'][1]]}/{PAPER['seeds']}",
           **_exact_entry(*PRESPECIFIED_RATES, settings, run_seeds),
           "mcnemar": mcnemar_power_entry(*PRESPECIFIED_RATES, settings["alpha"], settings["power"], run_seeds)}
    post: dict[str, Any] = {"label": "post hoc: this run's primary failure rates"}
    if primary["available"]:
        post.update(_exact_entry(primary["rate"][a], primary["rate"][b], settings, run_seeds))
    else:
        post.update(seeds_per_agent=None, note=primary["note"])
    return {"prespecified": pre, "post_hoc_primary": post}
