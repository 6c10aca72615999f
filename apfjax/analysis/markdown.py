"""report.md from the statistics of a run (compute_stats() output in report.py).

The report leads with the pre-registered primary endpoint, then the secondary one,
then the other statistics. Each comes with a one-line definition above its table;
the paper's numbers sit beside this run's for the DDPG / APF-DDPG pair.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

from . import clips, plots
from .greedy import greedy_lines

__all__ = ["PAPER", "fmt", "summary_lines", "render_markdown"]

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
    agent = config.get("agent") if isinstance(config.get("agent"), Mapping) else {}
    own = agent.get("algorithm")  # the agent's own section bears its name
    for name in ("env", "agent", own, "apf", "train"):
        items = _scalars(config.get(name)) if name is not None else []
        if items:
            lines.append(f"- `{name}`: " + ", ".join(f"`{s}`" for s in items))
        elif name == own and isinstance(config.get(name), Mapping):
            lines.append(f"- `{name}`: no fields of its own")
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


def _paper_section(st: Mapping) -> list[str]:
    """The paper's numbers beside this run's, for the DDPG / APF-DDPG pair only."""
    comp = next((c for c in st["comparisons"] if (c["a"], c["b"]) == PAPER["pair"]), None)
    if comp is None:
        return []
    tt, pt, fa, n_seeds = comp["ttest"], comp["paired_t"], st["failures"], st["seeds"]
    md = ["## Comparison with the paper", "",
          f"The paper used {PAPER['seeds']} seeds × 2000 episodes per agent; "
          "the comparison is only like for like when this run does too.", "",
          "| Statistic | This run | Paper |", "|---|---|---|"]
    note = f" — {tt['note']}" if tt.get("note") else ""
    md.append(f"| The paper's test: Student's t, seed-averaged curves, {tt['on']}{_pair_label(tt)} | "
              f"{fmt(tt['t'], '.4g')}{note} | {PAPER['ttest']['t']} |")
    md.append(f"| p-value (two-sided) | {fmt(tt['p'])} | {PAPER['ttest']['p']:.1e} |")
    note = f" — {pt['note']}" if pt.get("note") else ""
    md.append(f"| Paired t, per-seed last-{pt['window']} means, APF-X − X{_pair_label(pt)} | "
              f"{fmt(pt['t'], '.4g')}{note} | not reported |")
    md.append(f"| Paired t's p | {fmt(pt['p'])} | not reported |")
    for a in PAPER["pair"]:
        md.append(f"| Failed seeds (last-{fa['window']} return below {fa['threshold']:g}), "
                  f"{plots.agent_label(a)} | {fa[a]}/{n_seeds} | "
                  f"{PAPER['failures'][a]}/{PAPER['seeds']} |")
    md += ["", "Student's t is the paper's test: it takes the episodes of the two "
           "seed-averaged curves as independent samples, so its p-value ignores how "
           "much the seeds vary and comes out tiny for small, seed-driven differences. "
           "The paired t-test takes the seeds as the samples, seed i of X with seed i of "
           "APF-X (both start from the same key).", ""]
    return md



# --------------------------------------------------------------------------- helpers

def _pct(v, signed: bool = False) -> str:
    return "unavailable" if v is None else format(v, "+.0%" if signed else ".0%")


# the primary pair's tests by their stats.json keys (report.primary_test names the deciding one)
TEST_NAMES = {"mcnemar": "McNemar's exact test", "fisher": "Fisher's exact test", "boschloo": "Boschloo's exact test"}


def _reading(test: Mapping, alpha: float) -> str:
    """What the deciding test of one pair's primary failures shows, in words, and which
    of the secondary exact tests agree."""
    decided = test["decided_by"]
    p = test[decided]["p"]
    if p is None:
        return "unavailable"
    others = [k for k in ("mcnemar", "fisher", "boschloo") if k != decided and test[k]["p"] is not None]
    agree = [TEST_NAMES[k] for k in others if (test[k]["p"] <= alpha) == (p <= alpha)]
    also = f"; {' and '.join(agree)} agree" if agree else f"; {' and '.join(TEST_NAMES[k] for k in others)} differ"
    if p > alpha:
        return f"no detectable difference ({TEST_NAMES[decided]}, α = {alpha:g}{also})"
    more = "less" if test["rate_difference"]["difference"] < 0 else "more"
    return (f"{plots.agent_label(test['b'])} fails {more} often than "
            f"{plots.agent_label(test['a'])} ({TEST_NAMES[decided]}, α = {alpha:g}{also})")


def _primary_heading(pr: Mapping) -> str:
    return f"failed seeds by {_metric_words(pr)} over the last {pr['window']} episodes"


def _metric_words(pr: Mapping) -> str:
    return "success rate" if pr["metric"] == "success" else "mean return"


def summary_lines(st: Mapping) -> list[str]:
    """The console summary of a report: the primary endpoint first, then the paper's
    t-test, rounded (two significant digits for the primary p-values, three for t)."""
    pr, n = st["primary"], st["seeds"]
    op = "success" if pr["metric"] == "success" else "return"
    thr = f"{pr['threshold']:.0%}" if pr["metric"] == "success" else f"{pr['threshold']:g}"
    head = f"primary ({op} < {thr} over the last {pr['window']})"
    if not pr["available"]:
        first = f"{head}: unavailable, {pr['note']}"
    else:
        first = f"{head}: " + ", ".join(
            f"{a} {pr['failed'][a]}/{n}" + (" failed" if i == 0 else "")
            for i, a in enumerate(st["agents"]))
        tests = [f"{t['a']} vs {t['b']}: " if len(pr["pairs"]) > 1 else "" for t in pr["pairs"]]
        tests = [f"{lead}McNemar p = {fmt(t['mcnemar']['p'], '.2g')}, Fisher p = {fmt(t['fisher']['p'], '.2g')}, "
                 f"Boschloo p = {fmt(t['boschloo']['p'], '.2g')} ({TEST_NAMES[t['decided_by']]} decides)"
                 for lead, t in zip(tests, pr["pairs"])]
        first += "".join(f"; {t}" for t in tests)
    tt = st["ttest"]
    second = (f"the paper's t-test ({tt['on']}, per-episode): t = {fmt(tt['t'])}, "
              f"p = {fmt(tt['p'])}" if tt.get("t") is not None else
              f"the paper's t-test: unavailable ({tt.get('note', 'undefined')})")
    return [first, second]


# --------------------------------------------------------------------------- sections

def _notes_banner(st: Mapping) -> list[str]:
    md = []
    for note in st.get("notes") or []:
        md += [f"> {note}", ""]
    return md


def _primary_section(st: Mapping) -> list[str]:
    pr, nl, co, nf = st["primary"], st["never_learned"], st["collapsed"], st["non_failed_return"]
    label, n_seeds, cfg = plots.agent_label, st["seeds"], st["settings"]
    md = [f"## Primary endpoint: {_primary_heading(pr)}", ""]
    if not pr["available"]:
        return md + [f"Unavailable: {pr['note']}.", ""]
    ci_pct = f"{cfg['ci']:.0%}"
    what = _metric_words(pr)
    decides = TEST_NAMES[pr["decided_by"]]
    md += [f"Definition: {pr['definition']}; `report.primary_endpoint` = `{pr['endpoint']}`. "
           "Seed i of X and seed i of APF-X start from the same key, so the agents are "
           "paired by seed id. The exact McNemar test (two-sided) asks whether X and APF-X "
           "fail at the same rate from the discordant seeds alone: X only failed, APF-X only "
           "failed. Fisher's and Boschloo's exact tests (both two-sided) ask the same of the "
           "two failure counts taken as independent samples. "
           f"{decides} decides (`report.primary_test` = `{pr['decided_by']}`); the other "
           "two are secondary. The interval of the difference APF-X − X in "
           f"failure rates is Newcombe's {ci_pct} hybrid score interval. A failed seed "
           f"*never learned* when its {what} over a full window of {nl['window']} episodes "
           f"never reached {pr['threshold']:g} (the first {nl['window'] - 1} episodes, with "
           "no full window, do not count), and *collapsed* when it reached it at some "
           "episode and fell below it by the end. The last column "
           f"is the mean last-{st['failures']['window']} environment return of the seeds "
           f"that did not fail, with a {ci_pct} percentile-bootstrap interval over those "
           f"seeds ({cfg['bootstrap_samples']} resamples, generator seed {cfg['seed']}).", "",
           "| Agent | Failed seeds | Rate | Never learned | Collapsed | "
           f"Return of the other seeds [{ci_pct} CI] |", "|---|---|---|---|---|---|"]
    for a in st["agents"]:
        r = nf[a]
        ret = (f"{r['mean']:.2f} [{fmt(r['ci_low'], '.2f')}, {fmt(r['ci_high'], '.2f')}] "
               f"({r['seeds']} seeds)" if r["mean"] is not None else r.get("note", "—"))
        md.append(f"| {label(a)} | {pr['failed'][a]}/{n_seeds} | {pr['rate'][a]:.0%} | "
                  f"{nl['count'][a]} | {co['count'][a]} | {ret} |")
    if pr["pairs"]:
        md += ["", f"| Pair | Seeds: X only failed / APF-X only / both / neither | McNemar's p | "
               f"Δ failure rate, APF-X − X [{ci_pct} CI] | Fisher's p | Boschloo's p | Reading |",
               "|---|---|---|---|---|---|---|"]
        for t in pr["pairs"]:
            rd, mc = t["rate_difference"], t["mcnemar"]
            md.append(f"| {label(t['b'])} vs {label(t['a'])} | {mc['a_only']} / {mc['b_only']} / "
                      f"{mc['both']} / {mc['neither']} | {fmt(mc['p'])} | {_pct(rd['difference'], True)} "
                      f"[{_pct(rd['ci_low'], True)}, {_pct(rd['ci_high'], True)}] | "
                      f"{fmt(t['fisher']['p'])} | {fmt(t['boschloo']['p'])} | "
                      f"{_reading(t, cfg['alpha'])} |")
    md += [""]
    if any(pr["seeds"][a] for a in st["agents"]):
        md += ["Failed seeds (seed ids): " + "; ".join(
            f"{label(a)}: {pr['seeds'][a] or 'none'}"
            + (f" (never learned {nl['seeds'][a] or 'none'}, collapsed {co['seeds'][a] or 'none'})"
               if pr["seeds"][a] else "")
            for a in st["agents"]) + ".", ""]
    return md


def _secondary_section(st: Mapping, figures: Sequence[str]) -> list[str]:
    tts, comps, label = st["time_to_success"], st["comparisons"], plots.agent_label
    md = [f"## Secondary endpoint: episodes until a {tts['threshold']:.0%} success rate", ""]
    if not tts["available"]:
        return md + [f"Unavailable: {tts['note']}.", ""]
    md += [f"Definition: {tts['definition']}. The log-rank test (two-sided) compares X "
           "with APF-X; its z is negative when APF-X reaches the rate sooner. The median is "
           "the Kaplan–Meier median: the first episode by which the estimated fraction of "
           "seeds that have reached the rate is at least a half ('not reached' when it "
           "stays below).", "",
           "| Agent | Reached | Censored | Median episodes (Kaplan–Meier) |", "|---|---|---|---|"]
    for a in st["agents"]:
        e = tts["agents"][a]
        med = "not reached" if e["median_episodes"] is None else f"{e['median_episodes']:.0f}"
        md.append(f"| {label(a)} | {e['events']} | {e['censored']} | {med} |")
    if comps:
        md += ["", "| Pair | Log-rank z | p |", "|---|---|---|"]
        for c in comps:
            lr = c["log_rank"]
            z = fmt(lr["statistic"], ".3g", lr.get("note", "unavailable"))
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {z} | {fmt(lr['p'])} |")
    md += [""]
    if "fig_time_to_success.png" in figures:
        md += ["![fig_time_to_success](fig_time_to_success.png)", ""]
    return md


def _return_failures_section(st: Mapping) -> list[str]:
    """The failures by the return threshold (Fisher's test), when the primary is the other one."""
    fa, comps, label, n_seeds = st["failures"], st["comparisons"], plots.agent_label, st["seeds"]
    md = ["## Failed seeds by return", "",
          f"Definition: {fa['criterion']}; Fisher's exact test (two-sided) asks whether "
          "X and APF-X fail at the same rate, from the 2×2 table of failed and other seeds; "
          "the odds ratio is X's odds of failing over APF-X's.", "",
          "| Agent | Failed seeds | Rate |", "|---|---|---|"]
    for a in st["agents"]:
        md.append(f"| {label(a)} | {fa[a]}/{n_seeds} | {fa['rate'][a]:.0%} |")
    if comps:
        md += ["", "| Pair | Fisher's p | Odds ratio |", "|---|---|---|"]
        for c in comps:
            md.append(f"| {label(c['a'])} vs {label(c['b'])} | {fmt(c['fisher']['p'])} | "
                      f"{fmt(c['fisher']['odds_ratio'], missing='undefined (a zero cell)')} |")
    md += [""]
    if any(fa["seeds"][a] for a in st["agents"]):
        md += ["Failed seeds (seed ids): " + "; ".join(
            f"{label(a)}: {fa['seeds'][a] or 'none'}" for a in st["agents"]) + ".", ""]
    return md


def _auc_section(st: Mapping) -> list[str]:
    comps, label, cfg = st["comparisons"], plots.agent_label, st["settings"]
    ci_pct = f"{cfg['ci']:.0%}"
    w = st["windows"]["auc"]
    early = (f"episodes 0–{w['used'] - 1}" if w["used"] == w["configured"] else
             f"here episodes 0–{w['used'] - 1}, as the run has only {st['episodes']}")
    md = ["## Area under the learning curve", "",
          f"Definition: a seed's AUC is its mean environment return per episode over all "
          f"{st['episodes']} episodes, and, as an exploratory window, over its first "
          f"min({w['configured']}, episodes) episodes ({early}); the difference "
          f"APF-X − X pairs the agents by seed index, the mean over i of AUC(APF-X, seed i) − "
          f"AUC(X, seed i) (seed i of both agents starts from the same seed key), with a "
          f"{ci_pct} percentile-bootstrap interval that resamples the seed indices "
          f"({cfg['bootstrap_samples']} resamples, generator seed {cfg['seed']}), and the "
          "paired t-test (two-sided) of the per-seed differences.", "",
          f"| Agent | AUC, all episodes (mean ± std over seeds) | "
          f"AUC, episodes 0–{w['used'] - 1} (exploratory) |", "|---|---|---|"]
    for a in st["agents"]:
        e, al = st["auc"][a]["early"], st["auc"][a]["all"]
        md.append(f"| {label(a)} | {al['mean']:.2f} ± {al['std']:.2f} | "
                  f"{e['mean']:.2f} ± {e['std']:.2f} |")
    if comps:
        md += ["", f"| Pair | Δ AUC all [{ci_pct} CI] | paired t's p, AUC all | "
               f"Δ AUC 0–{w['used'] - 1}, exploratory [{ci_pct} CI] | paired t's p, exploratory |",
               "|---|---|---|---|---|"]
        for c in comps:
            cells = [f"{fmt(c['auc'][k]['difference'], '.2f')} "
                     f"[{fmt(c['auc'][k]['ci_low'], '.2f')}, "
                     f"{fmt(c['auc'][k]['ci_high'], '.2f')}] | {fmt(c['auc'][k]['paired_t']['p'])}"
                     for k in ("all", "early")]
            md.append(f"| {label(c['b'])} − {label(c['a'])} | {cells[0]} | {cells[1]} |")
    return md + [""]


def _final_section(st: Mapping) -> list[str]:
    label, n_seeds, lw = plots.agent_label, st["seeds"], st["failures"]["window"]
    md = [f"## Final performance (per-seed mean over the last {lw} episodes)", "",
          f"Definition: each seed's mean environment return and success rate over its last "
          f"{lw} episodes; mean and std (ddof 0) over all seeds, failed or not.", ""]
    if n_seeds < 2:
        md += [f"Only {n_seeds} seed: the bootstrap intervals and the std are degenerate, "
               "and the two-sample tests and the power calculations are unavailable.", ""]
    md += ["| Agent | Mean return | Std | Success rate |", "|---|---|---|---|"]
    for a in st["agents"]:
        f = st["final"][a]
        md.append(f"| {label(a)} | {fmt(f['mean'], '.2f')} | {fmt(f['std'], '.2f')} | "
                  f"{fmt(f.get('success_rate_last_window'), '.1%')} |")
    return md + [""]


def _ttest_section(st: Mapping) -> list[str]:
    comps, label, cfg = st["comparisons"], plots.agent_label, st["settings"]
    md = ["## The paper's t-test", "",
          "Definition: the paper's test, Student's t between the two seed-averaged "
          f"per-episode curves ({cfg['ttest_on']}) of X and APF-X (t < 0 when APF-X is "
          "better), taking the n episodes of each curve as independent samples. It is "
          "shown to compare with the paper, not as a test of X against APF-X: the seed is "
          "the unit that varies between repeats of the experiment, and the episodes of one "
          "learning curve are neither independent nor identically distributed, so its "
          "p-value does not measure how far the difference exceeds the spread between "
          "seeds. The tests above take the seed as the unit.", "",
          "| Pair | t | p | n |", "|---|---|---|---|"]
    for c in comps:
        tt = c["ttest"]
        md.append(f"| {label(c['a'])} vs {label(c['b'])} | {fmt(tt['t'], '.4g')} | "
                  f"{fmt(tt['p'])} | {tt.get('n_per_sample', '—')} |")
    return md + [""]


def _seeds(v, note: str | None = None) -> str:
    if v is not None:
        return str(v)
    return note or "none suffices (no observed effect)"


def _power_section(st: Mapping) -> list[str]:
    comps, label, cfg, n_seeds = st["comparisons"], plots.agent_label, st["settings"], st["seeds"]
    pre = comps[0]["power"]["prespecified"]
    mc = pre["mcnemar"]
    md = [f"## Seeds per agent for {cfg['power']:.0%} power", "",
          f"Pre-specified: for the paper's failure rates, {pre['rate_a']:.0%} vs "
          f"{pre['rate_b']:.0%} ({pre['label'].split(', ', 1)[1]}), at α = {cfg['alpha']:g} "
          f"(two-sided), McNemar's exact test reaches power {cfg['power']:g} first at "
          f"**{_seeds(mc['seeds_per_agent'], mc.get('note'))} seed pairs** (power "
          f"{fmt(mc['power_at_seeds_per_agent'], '.3f')}; {fmt(mc['power_at_run_seeds'], '.2f')} at "
          f"this run's {n_seeds}) and Fisher's exact test at "
          f"**{_seeds(pre['seeds_per_agent'], pre.get('note'))} seeds per agent** (power "
          f"{fmt(pre['power_at_seeds_per_agent'], '.3f')}; {fmt(pre['power_at_run_seeds'], '.2f')} at "
          f"this run's {n_seeds}). Both powers are exact and rise in a saw-tooth with n, so each "
          "figure is the smallest n that reaches the target. Fisher's sums, over both agents' "
          "binomial failure counts, the tables it rejects; McNemar's sums, over the discordant "
          "pairs, the counts it rejects when the agents fail independently: a lower bound for "
          "these runs, since the common keys correlate the agents' outcomes positively, which "
          "can only raise it.", "",
          f"Post hoc, from this run's observed effects (estimates from {n_seeds} seed(s) per "
          "agent, as uncertain as they are): the primary failure rates with the same exact "
          "Fisher power; the return-threshold failure rates with the normal-approximation "
          "two-proportion formula without continuity correction (Fleiss), which understates "
          "the seeds Fisher's test needs; the AUCs with the two-sample t-test at the "
          "observed Cohen's d (pooled sd), its power from the noncentral t distribution.", "",
          "| Pair | Primary failure rates | Seeds (exact Fisher) | Return failure rates | "
          "Seeds (normal approx.) | d, AUC all | Seeds (AUC all) | d, AUC early | "
          "Seeds (AUC early) |", "|---|---|---|---|---|---|---|---|---|"]
    for c in comps:
        p = c["power"]
        ph, fp = p["post_hoc_primary"], p["failures"]
        rates = (f"{ph['rate_a']:.0%} vs {ph['rate_b']:.0%}" if "rate_a" in ph else "unavailable")
        md.append(f"| {label(c['a'])} vs {label(c['b'])} | {rates} | "
                  f"{_seeds(ph['seeds_per_agent'], ph.get('note'))} | {fp['rate_a']:.0%} vs "
                  f"{fp['rate_b']:.0%} | {_seeds(fp['seeds_per_agent'])} | "
                  f"{fmt(p['auc_all']['cohens_d'])} | {_seeds(p['auc_all']['seeds_per_agent'])} | "
                  f"{fmt(p['auc_early']['cohens_d'])} | "
                  f"{_seeds(p['auc_early']['seeds_per_agent'])} |")
    return md + [""]


def render_markdown(st: Mapping, config: Mapping, figures: Sequence[str], clips_record: Mapping | None = None) -> str:
    """report.md text from compute_stats() output; figures are paths relative to it;
    ``clips_record`` (``clips.read``): the Clips section's, last, if given."""
    comps = st["comparisons"]
    md = _notes_banner(st) + [_title(st), "", "## Configuration", ""]
    md += _config_lines(config, st) + [""]
    if not comps:
        md += [f"No comparison: {st['ttest']['note']}.", ""]
    md += _primary_section(st)
    md += greedy_lines(st)
    md += _secondary_section(st, figures)
    md += _paper_section(st)
    if st["primary"]["endpoint"] != "failure_return":
        md += _return_failures_section(st)
    md += _auc_section(st)
    md += _final_section(st)
    if comps:
        md += _ttest_section(st)
        md += _power_section(st)
    rest = [rel for rel in figures if rel != "fig_time_to_success.png"]
    md += ["## Figures", ""]
    for rel in rest:
        md += [f"![{Path(rel).stem}]({rel})", ""]
    return clips.with_section("\n".join(md).rstrip() + "\n", clips_record)
