"""report.md from the statistics of a run (compute_stats() output in report.py).

Each statistic comes with a one-line definition above its table; the paper's numbers
sit beside this run's for the DDPG / APF-DDPG pair.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

from . import plots
from .greedy import greedy_lines

__all__ = ["PAPER", "fmt", "render_markdown"]

# Numbers printed in the paper (20 seeds x 2000 episodes per agent).
PAPER = {
    "ttest": {"t": -19.1, "p": 5.8e-78},
    "failures": {"ddpg": 6, "apf_ddpg": 2},
    "seeds": 20,
    "pair": ("ddpg", "apf_ddpg"),
}


def fmt(v, spec: str = ".3g", missing: str = "unavailable") -> str:
    """`v` formatted with `spec`, or `missing` for None (an undefined statistic)."""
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
              f"{fmt(tt['t'], '.4g')}{note} | {PAPER['ttest']['t']} |")
    md.append(f"| p-value (two-sided) | {fmt(tt['p'])} | {PAPER['ttest']['p']:.1e} |")
    note = f" — {we['note']}" if we.get("note") else ""
    md.append(f"| Welch's t, per-seed last-{we['window']} means{_pair_label(we)} | "
              f"{fmt(we['t'], '.4g')}{note} | not reported |")
    md.append(f"| Welch's p | {fmt(we['p'])} | not reported |")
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
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {fmt(c['fisher']['p'])} | "
                      f"{fmt(c['fisher']['odds_ratio'], missing='undefined (a zero cell)')} |")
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
            cells = [f"{fmt(c['auc'][k]['difference'], '.2f')} "
                     f"[{fmt(c['auc'][k]['ci_low'], '.2f')}, "
                     f"{fmt(c['auc'][k]['ci_high'], '.2f')}]" for k in ("early", "all")]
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
               "and Welch's test and the AUC power calculations are unavailable.", ""]
    md += ["| Agent | IQM | CI low | CI high | Mean | Std | Success rate |",
           "|---|---|---|---|---|---|---|"]
    for a in agents:
        q, f = st["iqm"][a], st["final"][a]
        sr = f.get("success_rate_last_window")
        md.append(f"| {label(a)} | {fmt(q['iqm'], '.2f')} | "
                  f"{fmt(q['ci_low'], '.2f')} | {fmt(q['ci_high'], '.2f')} | "
                  f"{fmt(f['mean'], '.2f')} | {fmt(f['std'], '.2f')} | "
                  f"{fmt(sr, '.1%')} |")
    md += [""]
    md += greedy_lines(st)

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
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {fmt(tt['t'], '.4g')} | "
                      f"{fmt(tt['p'])} | {tt.get('n_per_sample', '—')} | "
                      f"{fmt(tt.get('n_eff_a'), '.1f')} | {fmt(tt.get('n_eff_b'), '.1f')} | "
                      f"{fmt(tt.get('p_n_eff'))} |")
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
                      f"{fmt(p['auc_early']['cohens_d'], '.3g', 'unavailable')} | "
                      f"{_seeds(p['auc_early']['seeds_per_agent'])} | "
                      f"{fmt(p['auc_all']['cohens_d'], '.3g', 'unavailable')} | "
                      f"{_seeds(p['auc_all']['seeds_per_agent'])} |")
        md += ["", f"The observed effects are estimates from {n_seeds} seed(s) per agent: "
               "the seeds needed are as uncertain as they are.", ""]

    md += ["## Figures", ""]
    for rel in figures:
        stem = Path(rel).stem
        md += [f"![{stem}]({rel})", ""]
    return "\n".join(md).rstrip() + "\n"
