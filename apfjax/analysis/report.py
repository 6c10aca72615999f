"""Turn a training run directory into figures, stats.json and report.md.

Input (OUT/): metrics.npz (agents, and arrays shaped (agents, seeds, episodes))
and config.yaml (the resolved config; only its `report` section is required to
exist, and even that falls back to defaults).

    python -m apfjax.analysis.report OUT [--report-dir DIR]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from apfjax.io_utils import write_text

from . import plots, stats

__all__ = [
    "REPORT_DEFAULTS",
    "PAPER",
    "load_run",
    "report_settings",
    "compute_stats",
    "render_markdown",
    "write_report",
    "main",
]

REPORT_DEFAULTS = {
    "smooth_window": 100,
    "last_window": 100,
    "failure_threshold": -20.0,
    "ttest_on": "raw",
    "bootstrap_samples": 2000,
    "ci": 0.95,
    "seed": 0,
}

# Numbers printed in the paper (20 seeds x 2000 episodes per agent).
PAPER = {
    "ttest": {"t": -19.1, "p": 5.8e-78},
    "failures": {"ddpg": 6, "apf_ddpg": 2},
    "seeds": 20,
}

_METRIC_KEYS = ("env_return", "shaped_return", "length", "success", "collision",
                "final_distance", "apf_updates")


# --------------------------------------------------------------------------- input

def load_run(run_dir) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Read OUT/metrics.npz and OUT/config.yaml.

    Returns (agents, metrics, config): agents as a list of str; metrics maps each
    known key present in the file to an array of shape (agents, seeds, episodes);
    config is the YAML mapping as a plain dict ({} when the file is missing or empty).
    """
    run_dir = Path(run_dir)
    with np.load(run_dir / "metrics.npz", allow_pickle=False) as npz:
        if "agents" not in npz.files:
            raise ValueError("metrics.npz has no 'agents' array")
        if "env_return" not in npz.files:
            raise ValueError("metrics.npz has no 'env_return' array")
        agents = [str(a) for a in np.atleast_1d(npz["agents"])]
        metrics = {k: np.asarray(npz[k]) for k in _METRIC_KEYS if k in npz.files}
    if not agents:
        raise ValueError("metrics.npz lists no agents")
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
    """The config's `report` section over REPORT_DEFAULTS, validated."""
    section = config.get("report") or {}
    if not isinstance(section, Mapping):
        raise ValueError("config 'report' section must be a mapping")
    s = {**REPORT_DEFAULTS, **{k: v for k, v in section.items() if v is not None}}
    if s["ttest_on"] not in ("raw", "smoothed"):
        raise ValueError(f"report.ttest_on must be 'raw' or 'smoothed', got {s['ttest_on']!r}")
    for key in ("smooth_window", "last_window", "bootstrap_samples"):
        if int(s[key]) != s[key] or s[key] < 1:
            raise ValueError(f"report.{key} must be an integer >= 1, got {s[key]!r}")
        s[key] = int(s[key])
    s["failure_threshold"] = float(s["failure_threshold"])
    s["ci"] = float(s["ci"])
    s["seed"] = int(s["seed"])
    return s


# --------------------------------------------------------------------------- stats

def _pair(agents: Sequence[str]) -> tuple[int, int]:
    """Index order for two-agent tests: DDPG first when both paper agents are present,
    so a better APF-DDPG gives t < 0 like the paper; otherwise file order."""
    if set(agents) == {"ddpg", "apf_ddpg"}:
        return agents.index("ddpg"), agents.index("apf_ddpg")
    return 0, 1


def _failure_criterion(window: int, threshold: float) -> str:
    return (f"a seed fails when its mean environment return over its last {window} "
            f"episodes is strictly below {threshold:g}")


def compute_stats(agents: Sequence[str], metrics: Mapping[str, np.ndarray],
                  settings: Mapping) -> dict:
    """All numbers of the report as a JSON-ready dict (NaN / undefined -> None).

    metrics arrays: (agents, seeds, episodes); settings: from report_settings().
    """
    agents = list(agents)
    env = stats.check_finite("metrics.npz:env_return", metrics["env_return"])
    n_agents, n_seeds, n_eps = env.shape
    sw = min(settings["smooth_window"], n_eps)
    lw = min(settings["last_window"], n_eps)
    last = {a: stats.last_window_mean(env[i], lw) for i, a in enumerate(agents)}

    out: dict[str, Any] = {
        "agents": agents,
        "seeds": n_seeds,
        "episodes": n_eps,
        "windows": {
            "smooth": {"configured": settings["smooth_window"], "used": sw},
            "last": {"configured": settings["last_window"], "used": lw},
        },
        "settings": dict(settings),
    }

    # Student's t between seed-averaged per-episode curves (the paper's test).
    on = settings["ttest_on"]
    ttest: dict[str, Any] = {"t": None, "p": None, "on": on}
    if n_agents != 2:
        ttest["note"] = f"needs exactly 2 agents, run has {n_agents}"
    elif n_eps < 2:
        ttest["note"] = "needs at least 2 episodes"
    else:
        ia, ib = _pair(agents)
        curves = env if on == "raw" else stats.moving_average(env, sw)
        mean_curves = curves.mean(axis=1)  # (agents, episodes)
        ttest.update(stats.student_ttest(mean_curves[ia], mean_curves[ib]))
        ttest.update(a=agents[ia], b=agents[ib], n_per_sample=n_eps)
        if on == "smoothed":
            ttest["smooth_window"] = sw
        if not math.isfinite(ttest["t"]):
            ttest["note"] = "undefined: both curves are constant"
    out["ttest"] = ttest

    # Welch on per-seed final performance: the seeds, not episodes, are the samples.
    welch: dict[str, Any] = {"t": None, "p": None, "on": "last_window_mean", "window": lw}
    if n_agents != 2:
        welch["note"] = f"needs exactly 2 agents, run has {n_agents}"
    elif n_seeds < 2:
        welch["note"] = f"needs at least 2 seeds per agent, run has {n_seeds}"
    else:
        ia, ib = _pair(agents)
        welch.update(stats.welch_ttest(last[agents[ia]], last[agents[ib]]))
        welch.update(a=agents[ia], b=agents[ib])
        if not math.isfinite(welch["t"]):
            welch["note"] = "undefined: every seed of both agents has the same score"
    out["welch"] = welch

    out["iqm"] = {}
    for a in agents:
        m, lo, hi = stats.iqm_bootstrap_ci(last[a], settings["bootstrap_samples"],
                                           settings["ci"], settings["seed"])
        out["iqm"][a] = {"iqm": m, "ci_low": lo, "ci_high": hi, "ci": settings["ci"],
                         "samples": settings["bootstrap_samples"], "on": "last_window_mean"}

    thr = settings["failure_threshold"]
    failures: dict[str, Any] = {}
    seeds_failed = {}
    for a in agents:
        n, idx = stats.count_failures(last[a], thr)
        failures[a] = n
        seeds_failed[a] = idx
    failures.update(criterion=_failure_criterion(lw, thr), threshold=thr, window=lw,
                    out_of=n_seeds, seeds=seeds_failed)
    out["failures"] = failures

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
    for kind, label in (("smooth", "smoothing window"), ("last", "final-performance window")):
        if w[kind]["used"] < w[kind]["configured"]:
            lines.append(f"- Note: the {label} is {w[kind]['configured']} episodes in the "
                         f"config but the run has only {st['episodes']}, so "
                         f"{w[kind]['used']} is used.")
    return lines


def render_markdown(st: Mapping, config: Mapping, figures: Sequence[str]) -> str:
    """report.md text from compute_stats() output; figures are paths relative to it."""
    agents, n_seeds = st["agents"], st["seeds"]
    tt, we, fa = st["ttest"], st["welch"], st["failures"]
    md = ["# APF-DDPG vs DDPG: run report", "", "## Configuration", ""]
    md += _config_lines(config, st)

    md += ["", "## Comparison with the paper", "",
           f"The paper used {PAPER['seeds']} seeds × 2000 episodes per agent; "
           "the comparison is only like for like when this run does too.", "",
           "| Statistic | This run | Paper |", "|---|---|---|"]
    pair = _pair_label(tt)
    note = f" — {tt['note']}" if tt.get("note") else ""
    md.append(f"| Student's t, seed-averaged curves, {tt['on']}{pair} | "
              f"{_num(tt['t'], '.4g')}{note} | {PAPER['ttest']['t']} |")
    md.append(f"| p-value (two-sided) | {_num(tt['p'])} | {PAPER['ttest']['p']:.1e} |")
    pair = _pair_label(we)
    note = f" — {we['note']}" if we.get("note") else ""
    md.append(f"| Welch's t, per-seed last-{we['window']} means{pair} | "
              f"{_num(we['t'], '.4g')}{note} | not reported |")
    md.append(f"| Welch's p | {_num(we['p'])} | not reported |")
    for a in agents:
        paper = PAPER["failures"].get(a)
        paper_s = f"{paper}/{PAPER['seeds']}" if paper is not None else "—"
        md.append(f"| Failed seeds, {plots.agent_label(a)} | {fa[a]}/{n_seeds} | {paper_s} |")

    md += ["", f"Failure criterion: {fa['criterion']}.", "",
           "Student's t is the paper's test: it takes the episodes of the two "
           "seed-averaged curves as independent samples, so its p-value ignores how "
           "much the seeds vary and comes out tiny for small, seed-driven differences. "
           "Welch's test takes the seeds as the samples.", ""]
    if any(fa["seeds"][a] for a in agents):
        md += ["Failed seed indices: " + "; ".join(
            f"{plots.agent_label(a)}: {fa['seeds'][a] or 'none'}" for a in agents) + ".", ""]

    md += ["## Final performance (per-seed mean env return over the last "
           f"{fa['window']} episodes)", ""]
    ci = st["iqm"][agents[0]]
    md += [f"IQM = interquartile mean over seeds; the {ci['ci']:.0%} interval is a "
           f"percentile bootstrap over seeds with {ci['samples']} resamples.", ""]
    if n_seeds < 2:
        md += [f"Only {n_seeds} seed: the bootstrap interval and the std are degenerate "
               "and Welch's test is unavailable.", ""]
    md += ["| Agent | IQM | CI low | CI high | Mean | Std | Success rate |",
           "|---|---|---|---|---|---|---|"]
    for a in agents:
        q, f = st["iqm"][a], st["final"][a]
        sr = f.get("success_rate_last_window")
        md.append(f"| {plots.agent_label(a)} | {_num(q['iqm'], '.2f')} | "
                  f"{_num(q['ci_low'], '.2f')} | {_num(q['ci_high'], '.2f')} | "
                  f"{_num(f['mean'], '.2f')} | {_num(f['std'], '.2f')} | "
                  f"{_num(sr, '.1%')} |")

    md += ["", "## Figures", ""]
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
    st = write_report(args.run_dir, args.report_dir)
    tt, fa = st["ttest"], st["failures"]
    print(f"t = {_num(tt['t'])}, p = {_num(tt['p'])} ({tt['on']}); failures: " +
          ", ".join(f"{a} {fa[a]}/{st['seeds']}" for a in st["agents"]))
    print(f"wrote {Path(args.report_dir or args.run_dir) / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
