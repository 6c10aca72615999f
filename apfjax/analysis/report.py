"""Turn a training run directory into figures, stats.json and report.md.

Input (OUT/): metrics.npz (``agents`` and arrays shaped (agents, seeds, episodes),
see apfjax.metric_names) and config.yaml (the resolved config; only its ``report``
section is read, and a missing section or file means ReportConfig's defaults).

Each agent ``X`` is compared with its APF variant ``apf_X`` when the run has both;
an agent without a partner gets its own statistics only.

    python -m apfjax.analysis.report OUT [--report-dir DIR]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from apfjax import config as config_lib
from apfjax import metric_names
from apfjax.io_utils import write_text

from . import plots, stats

__all__ = [
    "PAPER",
    "load_run",
    "report_settings",
    "agent_pairs",
    "compute_stats",
    "render_markdown",
    "write_report",
    "main",
]

# Numbers printed in the paper (20 seeds x 2000 episodes per agent).
PAPER = {
    "ttest": {"t": -19.1, "p": 5.8e-78},
    "failures": {"ddpg": 6, "apf_ddpg": 2},
    "seeds": 20,
    "pair": ("ddpg", "apf_ddpg"),
}

APF_PREFIX = "apf_"


# --------------------------------------------------------------------------- input

def load_run(run_dir) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Read OUT/metrics.npz and OUT/config.yaml.

    Returns (agents, metrics, config): agents as a list of str; metrics maps each
    metrics.npz array present in the file to an array of shape (agents, seeds,
    episodes); config is the YAML mapping as a plain dict ({} when the file is
    missing or empty).
    """
    run_dir = Path(run_dir)
    with np.load(run_dir / "metrics.npz", allow_pickle=False) as npz:
        for key in (metric_names.AGENTS, "env_return"):
            if key not in npz.files:
                raise ValueError(f"metrics.npz has no {key!r} array")
        agents = [str(a) for a in np.atleast_1d(npz[metric_names.AGENTS])]
        metrics = {k: np.asarray(npz[k]) for k in metric_names.NAMES if k in npz.files}
    if not agents:
        raise ValueError("metrics.npz lists no agents")
    if len(set(agents)) != len(agents):
        raise ValueError(f"metrics.npz lists an agent twice: {agents}")
    shape = metrics["env_return"].shape
    if len(shape) != 3 or shape[0] != len(agents) or shape[1] < 1 or shape[2] < 1:
        raise ValueError(
            f"env_return must be (agents={len(agents)}, seeds>=1, episodes>=1), got {shape}"
        )
    for key, arr in metrics.items():
        if arr.shape != shape:
            raise ValueError(f"metrics.npz:{key} has shape {arr.shape}, expected {shape}")
        stats.check_finite(f"metrics.npz:{key}", arr)

    cfg_path = run_dir / "config.yaml"
    config = {}
    if cfg_path.exists():
        config = yaml.safe_load(cfg_path.read_text()) or {}
        if not isinstance(config, dict):
            raise ValueError(f"{cfg_path} must hold a YAML mapping")
    return agents, metrics, config


def report_settings(config: Mapping) -> dict:
    """The config's ``report`` section as a validated ReportConfig, as a dict.

    Keys the section leaves out (or sets to null) take ReportConfig's defaults; an
    unknown key or a bad value raises config.ConfigError naming ``report.<key>``.
    """
    section = config.get("report") or {}
    if not isinstance(section, Mapping):
        raise config_lib.ConfigError("config 'report' section must be a mapping")
    section = {k: v for k, v in section.items() if v is not None}
    settings = dataclasses.asdict(config_lib.from_dict({"report": section}).report)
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
    effective sample size of each curve and Welch's t recomputed with it."""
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
    ne_a, ne_b = stats.effective_sample_size(a), stats.effective_sample_size(b)
    eff = stats.ttest_effective(a, b, ne_a, ne_b)
    out.update(n_eff_a=ne_a, n_eff_b=ne_b, n_eff_method="geyer_initial_positive_sequence",
               t_n_eff=eff["t"], p_n_eff=eff["p"], df_n_eff=eff["df"])
    return out


def _pair_stats(a: str, b: str, ia: int, ib: int, env: np.ndarray, curves: np.ndarray,
                last: Mapping, auc: Mapping, failures: Mapping, settings: Mapping,
                sw: int) -> dict:
    """Every two-agent statistic of one (X, apf_X) pair."""
    n_seeds = env.shape[1]
    alpha, power = settings["alpha"], settings["power"]
    out: dict[str, Any] = {"a": a, "b": b}
    tt = _paper_ttest(curves, ia, ib, settings["ttest_on"], sw)
    out["ttest"] = {**tt, "a": a, "b": b}

    welch: dict[str, Any] = {"t": None, "p": None, "on": "last_window_mean",
                             "window": failures["window"], "a": a, "b": b}
    if n_seeds < 2:
        welch["note"] = f"needs at least 2 seeds per agent, run has {n_seeds}"
    else:
        welch.update(stats.welch_ttest(last[a], last[b]))
        if not math.isfinite(welch["t"]):
            welch["note"] = "undefined: every seed of both agents has the same score"
    out["welch"] = welch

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
                            "samples": settings["bootstrap_samples"], "pairing": "seed_index"}
        entry: dict[str, Any] = {"cohens_d": None, "seeds_per_agent": None,
                                 "method": "two_sample_t_noncentral_t"}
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
    fp: dict[str, Any] = {"rate_a": ra, "rate_b": rb, "method": "two_proportion_normal_approximation",
                          "seeds_per_agent": stats.seeds_for_power_proportions(ra, rb, alpha, power)}
    if fp["seeds_per_agent"] is None:
        fp["note"] = "equal failure rates: the observed effect is zero"
    out["power"]["failures"] = fp
    return out


def compute_stats(agents: Sequence[str], metrics: Mapping[str, np.ndarray],
                  settings: Mapping) -> dict:
    """All numbers of the report as a JSON-ready dict (NaN / undefined -> None).

    metrics arrays: (agents, seeds, episodes); settings: from report_settings().
    ``ttest`` and ``welch`` repeat the first pair's tests of ``comparisons``.
    """
    agents = list(agents)
    env = stats.check_finite("metrics.npz:env_return", metrics["env_return"])
    n_agents, n_seeds, n_eps = env.shape
    sw = min(settings["smooth_window"], n_eps)
    lw = min(settings["last_window"], n_eps)
    aw = min(settings["auc_episodes"], n_eps)
    last = {a: stats.last_window_mean(env[i], lw) for i, a in enumerate(agents)}
    pairs = agent_pairs(agents)

    out: dict[str, Any] = {
        "agents": agents,
        "seeds": n_seeds,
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
                    failures, settings, sw)
        for a, b in pairs
    ]
    if out["comparisons"]:
        out["ttest"] = out["comparisons"][0]["ttest"]
        out["welch"] = out["comparisons"][0]["welch"]
    else:
        note = (f"needs an agent X and its APF variant {APF_PREFIX}X; this run has "
                f"{', '.join(agents)}")
        out["ttest"] = {"t": None, "p": None, "on": on, "note": note}
        out["welch"] = {"t": None, "p": None, "on": "last_window_mean", "window": lw, "note": note}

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


# --------------------------------------------------------------------------- markdown

def _num(v, spec: str = ".3g", missing: str = "unavailable") -> str:
    return missing if v is None else format(v, spec)


def _scalars(section, prefix: str = "") -> list[str]:
    """Flatten a config section into 'key=value' strings (nested keys dotted)."""
    items = []
    if isinstance(section, Mapping):
        for k, v in section.items():
            items += _scalars(v, f"{prefix}{k}.") if isinstance(v, Mapping) else \
                [f"{prefix}{k}={v}"]
    elif section is not None:
        items.append(f"{prefix.rstrip('.')}={section}")
    return items


def _pair_label(test: Mapping) -> str:
    if "a" not in test:
        return ""
    return f" ({plots.agent_label(test['a'])} vs {plots.agent_label(test['b'])})"


def _config_lines(config: Mapping, st: Mapping) -> list[str]:
    lines = []
    if config.get("preset") is not None:
        lines.append(f"- Preset: `{config['preset']}`")
    lines.append(f"- Data: {len(st['agents'])} agent(s) ({', '.join(st['agents'])}) × "
                 f"{st['seeds']} seed(s) × {st['episodes']} episode(s)")
    train = config.get("train") if isinstance(config.get("train"), Mapping) else {}
    if train.get("seeds") is not None or train.get("episodes") is not None:
        lines.append(f"- Configured: {train.get('seeds', '?')} seeds × "
                     f"{train.get('episodes', '?')} episodes")
    for name in ("env", "agent", "apf", "train"):
        items = _scalars(config.get(name))
        if items:
            lines.append(f"- `{name}`: " + ", ".join(f"`{s}`" for s in items))
    w = st["windows"]
    for kind, label in (("smooth", "smoothing window"), ("last", "final-performance window"),
                        ("auc", "early learning-curve window")):
        if w[kind]["used"] < w[kind]["configured"]:
            lines.append(f"- Note: the {label} is {w[kind]['configured']} episodes in the "
                         f"config but the run has only {st['episodes']}, so "
                         f"{w[kind]['used']} is used.")
    return lines


def _title(st: Mapping) -> str:
    paired = {x for p in st["pairs"] for x in p}
    parts = [f"{plots.agent_label(b)} vs {plots.agent_label(a)}" for a, b in st["pairs"]]
    parts += [plots.agent_label(a) for a in st["agents"] if a not in paired]
    return f"# {', '.join(parts)}: run report"


def _seeds(v) -> str:
    return "none suffices (no observed effect)" if v is None else str(v)


def _paper_section(st: Mapping) -> list[str]:
    """The paper's numbers beside this run's, for the DDPG / APF-DDPG pair only."""
    comp = next((c for c in st["comparisons"] if (c["a"], c["b"]) == PAPER["pair"]), None)
    if comp is None:
        return []
    tt, we, fa, n_seeds = comp["ttest"], comp["welch"], st["failures"], st["seeds"]
    md = ["## Comparison with the paper", "",
          f"The paper used {PAPER['seeds']} seeds × 2000 episodes per agent; "
          "the comparison is only like for like when this run does too.", "",
          "| Statistic | This run | Paper |", "|---|---|---|"]
    note = f" — {tt['note']}" if tt.get("note") else ""
    md.append(f"| Student's t, seed-averaged curves, {tt['on']}{_pair_label(tt)} | "
              f"{_num(tt['t'], '.4g')}{note} | {PAPER['ttest']['t']} |")
    md.append(f"| p-value (two-sided) | {_num(tt['p'])} | {PAPER['ttest']['p']:.1e} |")
    note = f" — {we['note']}" if we.get("note") else ""
    md.append(f"| Welch's t, per-seed last-{we['window']} means{_pair_label(we)} | "
              f"{_num(we['t'], '.4g')}{note} | not reported |")
    md.append(f"| Welch's p | {_num(we['p'])} | not reported |")
    for a in PAPER["pair"]:
        md.append(f"| Failed seeds, {plots.agent_label(a)} | {fa[a]}/{n_seeds} | "
                  f"{PAPER['failures'][a]}/{PAPER['seeds']} |")
    md += ["", "Student's t is the paper's test: it takes the episodes of the two "
           "seed-averaged curves as independent samples, so its p-value ignores how "
           "much the seeds vary and comes out tiny for small, seed-driven differences. "
           "Welch's test takes the seeds as the samples.", ""]
    return md


def render_markdown(st: Mapping, config: Mapping, figures: Sequence[str]) -> str:
    """report.md text from compute_stats() output; figures are paths relative to it."""
    agents, n_seeds = st["agents"], st["seeds"]
    fa, comps, label = st["failures"], st["comparisons"], plots.agent_label
    cfg = st["settings"]
    ci_pct = f"{cfg['ci']:.0%}"
    md = [_title(st), "", "## Configuration", ""]
    md += _config_lines(config, st)
    md += [""]
    if not comps:
        md += [f"No comparison: {st['ttest']['note']}.", ""]
    md += _paper_section(st)

    # ---------------------------------------------------------------- failures
    md += ["## Failures", "",
           f"Definition: {fa['criterion']}; Fisher's exact test (two-sided) asks whether "
           "X and APF-X fail at the same rate, from the 2×2 table of failed and other seeds; "
           "the odds ratio is X's odds of failing over APF-X's.", "",
           "| Agent | Failed seeds | Rate |", "|---|---|---|"]
    for a in agents:
        md.append(f"| {label(a)} | {fa[a]}/{n_seeds} | {fa['rate'][a]:.0%} |")
    if comps:
        md += ["", "| Pair | Fisher's p | Odds ratio |", "|---|---|---|"]
        for c in comps:
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {_num(c['fisher']['p'])} | "
                      f"{_num(c['fisher']['odds_ratio'], missing='undefined (a zero cell)')} |")
    md += [""]
    if any(fa["seeds"][a] for a in agents):
        md += ["Failed seed indices: " + "; ".join(
            f"{label(a)}: {fa['seeds'][a] or 'none'}" for a in agents) + ".", ""]

    # ---------------------------------------------------------------- AUC
    w = st["windows"]["auc"]
    early = (f"episodes 0–{w['used'] - 1}" if w["used"] == w["configured"] else
             f"here episodes 0–{w['used'] - 1}, as the run has only {st['episodes']}")
    md += ["## Area under the learning curve", "",
           f"Definition: a seed's AUC is its mean environment return per episode over its "
           f"first min({w['configured']}, episodes) episodes (early: {early}) and over all "
           f"{st['episodes']} episodes (all); the difference "
           f"APF-X − X pairs the agents by seed index, the mean over i of AUC(APF-X, seed i) − "
           f"AUC(X, seed i) (seed i of both agents starts from the same seed key), with a "
           f"{ci_pct} percentile-bootstrap interval that resamples the seed indices "
           f"({cfg['bootstrap_samples']} "
           f"resamples, generator seed {cfg['seed']}).", "",
           f"| Agent | AUC, episodes 0–{w['used'] - 1} (mean ± std over seeds) | "
           "AUC, all episodes |", "|---|---|---|"]
    for a in agents:
        e, al = st["auc"][a]["early"], st["auc"][a]["all"]
        md.append(f"| {label(a)} | {e['mean']:.2f} ± {e['std']:.2f} | "
                  f"{al['mean']:.2f} ± {al['std']:.2f} |")
    if comps:
        md += ["", f"| Pair | Δ AUC early [{ci_pct} CI] | Δ AUC all [{ci_pct} CI] |",
               "|---|---|---|"]
        for c in comps:
            cells = [f"{_num(c['auc'][k]['difference'], '.2f')} "
                     f"[{_num(c['auc'][k]['ci_low'], '.2f')}, "
                     f"{_num(c['auc'][k]['ci_high'], '.2f')}]" for k in ("early", "all")]
            md.append(f"| {label(c['b'])} − {label(c['a'])} | {cells[0]} | {cells[1]} |")
    md += [""]

    # ---------------------------------------------------------------- final IQM
    q0 = st["iqm"][agents[0]]
    md += ["## Final performance (per-seed mean env return over the last "
           f"{fa['window']} episodes)", "",
           f"Definition: IQM = interquartile mean over seeds of the last-{fa['window']} "
           f"means (25% trimmed from each end); the {q0['ci']:.0%} interval is a "
           f"percentile bootstrap over seeds with {q0['samples']} resamples.", ""]
    if n_seeds < 2:
        md += [f"Only {n_seeds} seed: the bootstrap intervals and the std are degenerate, "
               "and Welch's test and the power calculations are unavailable.", ""]
    md += ["| Agent | IQM | CI low | CI high | Mean | Std | Success rate |",
           "|---|---|---|---|---|---|---|"]
    for a in agents:
        q, f = st["iqm"][a], st["final"][a]
        sr = f.get("success_rate_last_window")
        md.append(f"| {label(a)} | {_num(q['iqm'], '.2f')} | "
                  f"{_num(q['ci_low'], '.2f')} | {_num(q['ci_high'], '.2f')} | "
                  f"{_num(f['mean'], '.2f')} | {_num(f['std'], '.2f')} | "
                  f"{_num(sr, '.1%')} |")
    md += [""]

    if comps:
        # ------------------------------------------------------------ t-test, n_eff
        md += ["## The paper's t-test and what its p-value is worth", "",
               "Definition: Student's t between the two seed-averaged per-episode curves "
               f"({cfg['ttest_on']}) of X and APF-X (t < 0 when APF-X is better), taking the "
               "n episodes as independent; n_eff = "
               "n / (1 + 2 Σ_k ρ_k) is each curve's effective sample size from its sample "
               "autocorrelation ρ_k, the sum truncated by Geyer's initial positive sequence; "
               "'p with n_eff' is Welch's t-test of the same curve means and standard "
               "deviations counting each curve as n_eff values.", "",
               "| Pair | t | p | n | n_eff X | n_eff APF-X | p with n_eff |",
               "|---|---|---|---|---|---|---|"]
        for c in comps:
            tt = c["ttest"]
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {_num(tt['t'], '.4g')} | "
                      f"{_num(tt['p'])} | {tt.get('n_per_sample', '—')} | "
                      f"{_num(tt.get('n_eff_a'), '.1f')} | {_num(tt.get('n_eff_b'), '.1f')} | "
                      f"{_num(tt.get('p_n_eff'))} |")
        md += [""]

        # ------------------------------------------------------------ power
        md += [f"## Seeds per agent for {cfg['power']:.0%} power", "",
               f"Definition: the seeds per agent at which a two-sided test at α = "
               f"{cfg['alpha']:g} detects the observed effect with probability "
               f"{cfg['power']:g}: for the failure rates, the normal-approximation "
               "two-proportion formula without continuity correction (Fleiss); for the AUC, "
               "the two-sample t-test at the observed Cohen's d (pooled sd), its power "
               "from the noncentral t distribution, n found by search.", "",
               "| Pair | Failure rates | Seeds (failures) | d, AUC early | Seeds (AUC early) "
               "| d, AUC all | Seeds (AUC all) |", "|---|---|---|---|---|---|---|"]
        for c in comps:
            p = c["power"]
            fp = p["failures"]
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {fp['rate_a']:.0%} vs "
                      f"{fp['rate_b']:.0%} | {_seeds(fp['seeds_per_agent'])} | "
                      f"{_num(p['auc_early']['cohens_d'], '.3g', 'unavailable')} | "
                      f"{_seeds(p['auc_early']['seeds_per_agent'])} | "
                      f"{_num(p['auc_all']['cohens_d'], '.3g', 'unavailable')} | "
                      f"{_seeds(p['auc_all']['seeds_per_agent'])} |")
        md += ["", f"The observed effects are estimates from {n_seeds} seed(s) per agent: "
               "the seeds needed are as uncertain as they are.", ""]

    md += ["## Figures", ""]
    for rel in figures:
        stem = Path(rel).stem
        md += [f"![{stem}]({rel})", ""]
    return "\n".join(md).rstrip() + "\n"


# --------------------------------------------------------------------------- driver

def _write_text(path: Path, text: str) -> None:
    write_text(path, text)


def write_report(out_dir, report_dir=None) -> dict:
    """Analyse the run in `out_dir` and write figures, stats.json and report.md.

    Outputs go to `report_dir` (default: `out_dir`), each written atomically.
    Returns the dict saved as stats.json.
    """
    agents, metrics, config = load_run(out_dir)
    settings = report_settings(config)
    st = compute_stats(agents, metrics, settings)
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

    _write_text(dest / "stats.json", json.dumps(st, indent=2, allow_nan=False) + "\n")
    pngs = [p.name for p in figs if p.suffix == ".png"]
    _write_text(dest / "report.md", render_markdown(st, config, pngs))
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
    tt, fa = st["ttest"], st["failures"]
    print(f"t = {_num(tt['t'])}, p = {_num(tt['p'])} ({tt['on']}); failures: " +
          ", ".join(f"{a} {fa[a]}/{st['seeds']}" for a in st["agents"]))
    print(f"wrote {Path(args.report_dir or args.run_dir) / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
