"""Turn a training run directory into figures, stats.json and report.md.

Input (OUT/): metrics.npz (``agents`` and arrays shaped (agents, seeds, episodes),
see apfjax.metric_names), config.yaml (the resolved config; only its ``report``
section is read, and a missing section or file means ReportConfig's defaults) and
run_info.json, whose optional ``notes`` (a list of strings, caveats about the run)
head report.md and are copied into stats.json, and clips.json (``report --clips``),
whose clips still on disk end report.md (``clips``).

Each agent ``X`` is compared with its APF variant ``apf_X`` when the run has both;
an agent without a partner gets its own statistics only.

    python -m apfjax.analysis.report OUT [--report-dir DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from apfjax import config as config_lib, metric_names, run_files, seeds

from . import clips, endpoints, greedy, plots, stats
from .markdown import PAPER, render_markdown, summary_lines

__all__ = [
    "PAPER",
    "load_run",
    "load_notes",
    "report_settings",
    "agent_pairs",
    "compute_stats",
    "render_markdown",
    "write_report",
    "main",
]

APF_PREFIX = plots.APF_PREFIX


# --------------------------------------------------------------------------- input

def load_run(run_dir, metrics: Mapping | None = None) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Read OUT/metrics.npz and OUT/config.yaml (``apfjax.run_files``).

    Returns (agents, metrics, config): agents as a list of str; metrics maps each
    metrics.npz array present in the file to an array of shape (agents, seeds,
    episodes), or (agents, seeds, goals) for the greedy evaluation's, and ``seed_ids``
    to the (seeds,) seed ids (``apfjax.seeds.of_metrics``: the file's, else the
    config's); config is the YAML mapping as a plain dict ({} when the file is missing
    or empty). ``metrics``: the run's metrics.npz arrays as a caller holds them already
    (read from the file, or pooled in memory), so the file is not read again.
    """
    npz = run_files.read_metrics(str(run_dir)) if metrics is None else metrics
    for key in (metric_names.AGENTS, "env_return"):
        if key not in npz:
            raise ValueError(f"metrics.npz has no {key!r} array")
    agents = [str(a) for a in np.atleast_1d(npz[metric_names.AGENTS])]
    metrics = {k: np.asarray(npz[k]) for k in (*metric_names.NAMES, *metric_names.GREEDY) if k in npz}
    stored_ids = {k: np.asarray(npz[k]) for k in (metric_names.SEED_IDS,) if k in npz}
    if not agents:
        raise ValueError("metrics.npz lists no agents")
    if len(set(agents)) != len(agents):
        raise ValueError(f"metrics.npz lists an agent twice: {agents}")
    shape = metrics["env_return"].shape
    if len(shape) != 3 or shape[0] != len(agents) or shape[1] < 1 or shape[2] < 1:
        raise ValueError(
            f"env_return must be (agents={len(agents)}, seeds>=1, episodes>=1), got {shape}"
        )
    greedy.check_arrays(metrics, shape)  # (agents, seeds, goals)
    for key, arr in ((k, v) for k, v in metrics.items() if k not in metric_names.GREEDY):
        if arr.shape != shape:
            raise ValueError(f"metrics.npz:{key} has shape {arr.shape}, expected {shape}")
        stats.check_finite(f"metrics.npz:{key}", arr)

    config = run_files.read_config_mapping(str(run_dir), required=False)
    ids = seeds.of_metrics(stored_ids, seeds.of_raw_config(config), shape[1])
    if len(ids) != shape[1]:
        raise ValueError(f"metrics.npz:seed_ids has {len(ids)} ids for {shape[1]} seeds")
    repeated = sorted({i for i in ids if ids.count(i) > 1})
    if repeated:  # the agents are paired by seed id
        raise ValueError(f"metrics.npz:seed_ids repeats the seed id {repeated[0]}; allowed: each seed id once")
    metrics[metric_names.SEED_IDS] = np.asarray(ids)
    return agents, metrics, config


def load_notes(run_dir) -> list[str]:
    """The ``notes`` list of OUT/run_info.json ([] when the file or the key is absent).

    Raises ``UserError`` (a ValueError) unless it is a list of strings.
    """
    return list(run_files.read_run_info(str(run_dir)).get("notes", []))


def report_settings(config: Mapping) -> dict:
    """The config's ``report`` section as a validated ReportConfig, as a dict.

    Keys the section leaves out (or sets to null) take ReportConfig's defaults; an
    unknown key or a bad value raises config.ConfigError naming ``report.<key>``.
    """
    section = config.get("report") or {}
    if not isinstance(section, Mapping):
        raise config_lib.ConfigError("config 'report' section must be a mapping")
    section = {k: v for k, v in section.items() if v is not None}
    settings = dataclasses.asdict(config_lib.checked_section("report", section))
    for key in ("alpha", "power"):  # 1.0 is allowed by the config range but has no answer
        if settings[key] >= 1.0:
            raise config_lib.ConfigError(f"report.{key}={settings[key]!r} is out of range; "
                                         "allowed: > 0 and < 1")
    return settings


# --------------------------------------------------------------------------- stats

def agent_pairs(agents: Sequence[str]) -> list[tuple[str, str]]:
    """(X, apf_X) for every agent X whose APF variant apf_X is also in the run, in the
    order of X in `agents`. X comes first, so a better APF-X gives t < 0 like the paper."""
    names = set(agents)
    return [(a, APF_PREFIX + a) for a in agents
            if not a.startswith(APF_PREFIX) and APF_PREFIX + a in names]


def _failure_criterion(window: int, threshold: float) -> str:
    return (f"a seed fails when its mean environment return over its last {window} "
            f"episodes is strictly below {threshold:g}")


def _paper_ttest(curves: np.ndarray, ia: int, ib: int, on: str, sw: int) -> dict:
    """The paper's Student t between two seed-averaged curves (episodes,), beside the
    effective sample size of each curve: how many independent episodes it is worth."""
    a, b = curves[ia], curves[ib]
    n = a.size
    out: dict[str, Any] = {"t": None, "p": None, "on": on}
    if on == "smoothed":
        out["smooth_window"] = sw
    if n < 2:
        out["note"] = "needs at least 2 episodes"
        return out
    out.update(stats.student_ttest(a, b))
    out["n_per_sample"] = n
    if not math.isfinite(out["t"]):
        out["note"] = "undefined: both curves are constant"
    out.update(n_eff_a=stats.effective_sample_size(a), n_eff_b=stats.effective_sample_size(b),
               n_eff_method="geyer_initial_positive_sequence")
    return out


def _paired_t(x, y, what: str, **fields) -> dict:
    """The paired t-test of two agents' per-seed values (seeds,), seed i of both paired
    (they start from one key), as a stats.json entry: {"t", "p", "df", **fields}, t > 0
    when the second agent is higher; a ``note`` where it is undefined."""
    out: dict[str, Any] = {"t": None, "p": None, "df": None, **fields, "pairing": "seed_index"}
    n_seeds = len(x)
    if n_seeds < 2:
        out["note"] = f"needs at least 2 seeds per agent, run has {n_seeds}"
    else:
        out.update(stats.paired_ttest(x, y))
        if not math.isfinite(out["t"]):
            out["note"] = f"undefined: every seed's {what} differs between the agents by the same amount"
    return out


def _pair_stats(a: str, b: str, ia: int, ib: int, env: np.ndarray, curves: np.ndarray,
                last: Mapping, auc: Mapping, failures: Mapping, settings: Mapping,
                sw: int, primary: Mapping, tts: Mapping, seed_ids: Sequence[int]) -> dict:
    """Every two-agent statistic of one (X, apf_X) pair."""
    n_seeds = env.shape[1]
    alpha, power = settings["alpha"], settings["power"]
    out: dict[str, Any] = {"a": a, "b": b}
    out["primary"] = endpoints.primary_pair(a, b, primary, settings["ci"], seed_ids)
    out["boschloo"] = out["primary"]["boschloo"]
    out["log_rank"] = endpoints.log_rank_pair(a, b, tts)
    tt = _paper_ttest(curves, ia, ib, settings["ttest_on"], sw)
    out["ttest"] = {**tt, "a": a, "b": b}

    out["paired_t"] = _paired_t(last[a], last[b], "score", on="last_window_mean",
                                window=failures["window"], a=a, b=b)

    fisher = stats.fisher_failures(failures[a], n_seeds, failures[b], n_seeds)
    out["fisher"] = {**fisher, "alternative": "two-sided"}

    out["auc"] = {}
    out["power"] = {"alpha": alpha, "power": power}
    for kind in ("early", "all"):
        diff, lo, hi = stats.paired_bootstrap_ci(
            auc[a][kind]["per_seed"], auc[b][kind]["per_seed"],
            settings["bootstrap_samples"], settings["ci"], settings["seed"])
        out["auc"][kind] = {"episodes": auc[a][kind]["episodes"], "difference": diff,
                            "ci_low": lo, "ci_high": hi, "ci": settings["ci"],
                            "samples": settings["bootstrap_samples"], "pairing": "seed_index",
                            "exploratory": kind == "early"}
        out["auc"][kind]["paired_t"] = _paired_t(auc[a][kind]["per_seed"], auc[b][kind]["per_seed"],
                                                 "AUC", on="per_seed_auc")
        entry: dict[str, Any] = {"label": "post hoc: this run's Cohen's d", "cohens_d": None,
                                 "seeds_per_agent": None, "method": "two_sample_t_noncentral_t"}
        if n_seeds < 2:
            entry["note"] = f"needs at least 2 seeds per agent, run has {n_seeds}"
        else:
            d = stats.cohens_d(auc[a][kind]["per_seed"], auc[b][kind]["per_seed"])
            entry["cohens_d"] = d
            if math.isnan(d):
                entry["note"] = "no effect and no spread: every seed of both agents has the same AUC"
            elif math.isinf(d):
                entry.update(seeds_per_agent=2, note="the seeds do not vary: any 2 seeds tell the agents apart")
            else:
                entry["seeds_per_agent"] = stats.seeds_for_power_ttest(d, alpha, power)
                if entry["seeds_per_agent"] is None:
                    entry["note"] = ("the observed effect is zero" if d == 0 else
                                     "over 10^7 seeds: the observed effect is negligible")
        out["power"][f"auc_{kind}"] = entry

    ra, rb = failures[a] / n_seeds, failures[b] / n_seeds
    fp: dict[str, Any] = {"label": "post hoc: this run's return-threshold failure rates, normal "
                                   "approximation (it understates the seeds Fisher's exact test needs)",
                          "rate_a": ra, "rate_b": rb, "method": "two_proportion_normal_approximation",
                          "seeds_per_agent": stats.seeds_for_power_proportions(ra, rb, alpha, power)}
    if fp["seeds_per_agent"] is None:
        fp["note"] = "equal failure rates: the observed effect is zero"
    out["power"]["failures"] = fp
    out["power"].update(endpoints.fisher_power_entries(a, b, primary, settings, n_seeds))
    return out


def compute_stats(agents: Sequence[str], metrics: Mapping[str, np.ndarray],
                  settings: Mapping, notes: Sequence[str] = ()) -> dict:
    """All numbers of the report as a JSON-ready dict (NaN / undefined -> None).

    metrics arrays: (agents, seeds, episodes), and optionally ``seed_ids`` (seeds,)
    (default 0, 1, ...); settings: from report_settings(); notes: caveats about the
    run, copied to ``notes``. ``ttest``, ``paired_t``, ``boschloo``, ``log_rank`` and
    ``power`` repeat the first pair's entries of ``comparisons``;
    ``primary["pairs"]`` holds each pair's primary tests (``mcnemar``, ``fisher``,
    ``boschloo``) and ``primary["decided_by"]`` the one that decides.

    Seeds: ``seed_ids`` lists the seed id of each position on the seed axis, the
    order of every per-seed list (``*_per_seed``, ``last_window_mean``,
    ``time_to_success`` episodes, ...). The lists that name seeds,
    ``failures.seeds``, ``primary.seeds``, ``never_learned.seeds`` and
    ``collapsed.seeds``, hold seed ids (those of ``seed_ids``), not positions.
    """
    agents = list(agents)
    env = stats.check_finite("metrics.npz:env_return", metrics["env_return"])
    n_agents, n_seeds, n_eps = env.shape
    seed_ids = [int(i) for i in metrics.get(metric_names.SEED_IDS, range(n_seeds))]
    sw = min(settings["smooth_window"], n_eps)
    lw = min(settings["last_window"], n_eps)
    aw = min(settings["auc_episodes"], n_eps)
    last = {a: stats.last_window_mean(env[i], lw) for i, a in enumerate(agents)}
    pairs = agent_pairs(agents)

    out: dict[str, Any] = {
        "notes": list(notes),
        "agents": agents,
        "seeds": n_seeds,
        "seed_ids": seed_ids,
        "episodes": n_eps,
        "windows": {
            "smooth": {"configured": settings["smooth_window"], "used": sw},
            "last": {"configured": settings["last_window"], "used": lw},
            "auc": {"configured": settings["auc_episodes"], "used": aw},
        },
        "settings": dict(settings),
        "pairs": [list(p) for p in pairs],
    }

    out["iqm"] = {}
    for a in agents:
        m, lo, hi = stats.iqm_bootstrap_ci(last[a], settings["bootstrap_samples"],
                                           settings["ci"], settings["seed"])
        out["iqm"][a] = {"iqm": m, "ci_low": lo, "ci_high": hi, "ci": settings["ci"],
                         "samples": settings["bootstrap_samples"], "on": "last_window_mean"}

    thr = settings["failure_threshold"]
    failures: dict[str, Any] = {}
    seeds_failed, rates = {}, {}
    for a in agents:
        n, idx = stats.count_failures(last[a], thr)
        failures[a] = n
        seeds_failed[a] = idx
        rates[a] = n / n_seeds
    failures.update(criterion=_failure_criterion(lw, thr), threshold=thr, window=lw,
                    out_of=n_seeds, seeds=seeds_failed, rate=rates)
    out["failures"] = failures

    primary, never, collapsed = endpoints.primary_failures(agents, metrics, settings, lw, sw)
    out["primary"], out["never_learned"], out["collapsed"] = primary, never, collapsed
    out["non_failed_return"] = endpoints.non_failed_return(agents, last, primary, settings)
    tts = endpoints.time_to_success(agents, metrics, settings, sw)
    out["time_to_success"] = tts

    auc: dict[str, Any] = {}
    for i, a in enumerate(agents):
        auc[a] = {}
        for kind, first in (("early", aw), ("all", None)):
            per_seed, used = stats.learning_curve_auc(env[i], first)
            auc[a][kind] = {"episodes": used, "per_seed": per_seed.tolist(),
                            "mean": float(per_seed.mean()), "std": float(per_seed.std())}
    out["auc"] = auc

    on = settings["ttest_on"]
    curves = (env if on == "raw" else stats.moving_average(env, sw)).mean(axis=1)
    out["comparisons"] = [
        _pair_stats(a, b, agents.index(a), agents.index(b), env, curves, last, auc,
                    failures, settings, sw, primary, tts, seed_ids)
        for a, b in pairs
    ]
    primary["pairs"] = [c["primary"] for c in out["comparisons"]]
    if out["comparisons"]:
        first = out["comparisons"][0]
        for key in ("ttest", "paired_t", "boschloo", "log_rank", "power"):
            out[key] = first[key]
    else:
        note = (f"needs an agent X and its APF variant {APF_PREFIX}X; this run has "
                f"{', '.join(agents)}")
        out["ttest"] = {"t": None, "p": None, "on": on, "note": note}
        out["paired_t"] = {"t": None, "p": None, "on": "last_window_mean", "window": lw, "note": note}
        out["boschloo"] = {"p": None, "note": note}
        out["log_rank"] = {"statistic": None, "p": None, "note": note}
        out["power"] = {"note": note}

    for section in (failures, primary, never, collapsed):  # positions -> seed ids, once every test has run
        section["seeds"] = {a: [seed_ids[i] for i in positions] for a, positions in section["seeds"].items()}

    final = {}
    for i, a in enumerate(agents):
        entry = {
            "last_window_mean": last[a].tolist(),
            "mean": float(last[a].mean()),
            # ddof=0 keeps a one-seed run defined; it matches the figures' bands.
            "std": float(last[a].std()),
        }
        if "success" in metrics:
            per_seed = stats.last_window_mean(metrics["success"][i], lw)
            entry["success_rate_last_window"] = float(per_seed.mean())
            entry["success_rate_last_window_per_seed"] = per_seed.tolist()
        if "collision" in metrics:
            entry["collision_rate_last_window"] = float(
                stats.last_window_mean(metrics["collision"][i], lw).mean())
        for key in ("length", "final_distance", "shaped_return"):
            if key in metrics:
                entry[f"{key}_last_window_mean"] = float(
                    stats.last_window_mean(metrics[key][i], lw).mean())
        if "apf_updates" in metrics:
            entry["apf_updates_final_mean"] = float(metrics["apf_updates"][i, :, -1].mean())
        final[a] = entry
    out["final"] = final
    if "greedy_success" in metrics:
        out["greedy"] = greedy.greedy_stats(agents, metrics, pairs, settings)
    return _json_safe(out)


def _json_safe(obj):
    """Plain-Python copy with NaN/inf -> None, so json.dumps(allow_nan=False) works."""
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


# --------------------------------------------------------------------------- driver

def write_report(out_dir, report_dir=None, metrics: Mapping | None = None) -> dict:
    """Analyse the run in `out_dir` and write figures, stats.json and report.md.

    Outputs go to `report_dir` (default: `out_dir`), each written atomically.
    ``metrics``: the run's metrics.npz arrays when the caller holds them (see
    ``load_run``). Returns the dict saved as stats.json.
    """
    agents, metrics, config = load_run(out_dir, metrics)
    settings = report_settings(config)
    st = compute_stats(agents, metrics, settings, load_notes(out_dir))
    dest = Path(report_dir) if report_dir is not None else Path(out_dir)
    dest.mkdir(parents=True, exist_ok=True)

    sw, lw = st["windows"]["smooth"]["used"], st["windows"]["last"]["used"]
    figs = plots.fig_returns(metrics["env_return"], agents, sw, dest)
    figs += plots.fig_last100(metrics["env_return"], agents, lw,
                              settings["failure_threshold"], dest)
    if "success" in metrics:
        figs += plots.fig_success(metrics["success"], agents, sw, dest)
    if "length" in metrics:
        figs += plots.fig_length(metrics["length"], agents, sw, dest)
    if st["time_to_success"]["available"]:
        figs += plots.fig_time_to_success(st["time_to_success"], agents, dest)

    run_files.write_stats(str(dest), st)
    pngs = [p.name for p in figs if p.suffix == ".png"]
    kept = clips.read(str(out_dir)) if dest.resolve() == Path(out_dir).resolve() else None  # report --clips
    run_files.write_report(str(dest), render_markdown(st, config, pngs, kept))
    return st


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m apfjax.analysis.report",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", help="training output directory (metrics.npz, config.yaml)")
    parser.add_argument("--report-dir", default=None,
                        help="where to write the report (default: run_dir)")
    args = parser.parse_args(argv)
    try:
        st = write_report(args.run_dir, args.report_dir)
    except (OSError, ValueError) as err:  # a missing file, a bad array or setting
        print(f"report: {args.run_dir}: {err}", file=sys.stderr)
        return 2
    for line in summary_lines(st):
        print(line)
    print(f"wrote {run_files.path(args.report_dir or args.run_dir, run_files.REPORT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
