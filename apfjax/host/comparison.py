"""The comparison across a sweep's points, written into the sweep directory.

- ``comparison.md``: the confirmatory hypotheses, when the sweep file names them
  (``confirmatory``: each hypothesis a point, its primary test's p-value, Holm's
  step-down decision at the family-wise level, and McNemar's power), the endpoint
  table (one row per point and agent pair X / APF-X, in the sweep's order: the
  primary and secondary endpoints with their tests and intervals, the failures split
  into never learned and collapsed, greedy success, the paper's t-test, wall time and
  device), the final performance per agent, and the points without a complete result
  (e.g. parts still missing);
- ``comparison.csv`` and ``comparison.json``: one row per point and agent with the
  same numbers;
- ``fig_sweep.png``: each point's last-window return per agent.

Every number comes from a point's ``stats.json`` (the report) and ``run_info.json``
(timing); ``endpoint_values`` is the one place that reads the endpoint keys.
"""

from __future__ import annotations

import csv
import io
import os
from typing import Callable, Mapping, NamedTuple

import numpy as np

from apfjax import io_utils, run_files
from apfjax.metric_names import NAMES as METRIC_NAMES

NA = "n/a"  # a statistic the point's report does not hold
MARKDOWN, CSV, JSON, FIGURE = "comparison.md", "comparison.csv", "comparison.json", "fig_sweep.png"


class PointResult(NamedTuple):
    """A point with a complete result."""

    name: str
    overrides: dict  # the point's own settings, one column each in the CSV
    run_dir: str  # metrics.npz and stats.json: the point's run, or its pooled parts
    timed_dirs: list  # the run directories whose run_info.json time it (the parts, or run_dir)
    last_window: int  # report.last_window
    stats: dict | None  # its stats.json (None: no report)
    metrics: dict | None = None  # run_dir's metrics.npz as read already (None: read it)


# ------------------------------------------------------------------------ reading the report
def _pair_of(stats: dict, agent: str) -> tuple[int, list] | None:
    """(index, [X, APF-X]) of the pair that ``agent`` belongs to, from stats["pairs"]."""
    for i, pair in enumerate(stats.get("pairs") or []):
        if agent in pair:
            return i, list(pair)
    return None


def _get(mapping, *path):
    """mapping[path[0]][path[1]]...; None where a key is missing."""
    for key in path:
        if not isinstance(mapping, dict) or key not in mapping:
            return None
        mapping = mapping[key]
    return mapping


def endpoint_values(stats: dict | None, agent: str) -> dict:
    """One agent's endpoint numbers from its point's stats.json, flat (a CSV row's
    worth; the pair's tests repeat on both agents' rows); None where the report does
    not hold the statistic. The keys read (``comparisons[i]`` is the agent's pair):

    - ``primary.failed.<agent>``, ``primary.out_of``: the primary endpoint's failed
      seeds; ``comparisons[i].primary``: ``decided_by`` (the test that decides),
      ``mcnemar.p``, ``fisher.p``, ``boschloo.p`` and
      ``rate_difference.{difference, ci_low, ci_high}`` (APF-X minus X);
    - ``never_learned.count.<agent>``, ``collapsed.count.<agent>``: the failures that
      never reached the threshold, and that reached it and fell back;
    - ``time_to_success.agents.<agent>.{median_episodes, events}``: the secondary
      endpoint (Kaplan-Meier median, seeds that reached it); ``comparisons[i].log_rank.p``;
    - ``greedy.agents.<agent>.success_rate.{mean, ci_low, ci_high}``: the greedy
      evaluation of the final policies;
    - ``comparisons[i].ttest.{t, p}``: the paper's t-test on the seed-averaged
      per-episode curves.
    """
    stats = stats or {}
    found = _pair_of(stats, agent)
    pair = {}
    if found is not None and found[0] < len(stats.get("comparisons") or []):
        pair = stats["comparisons"][found[0]]
    greedy = _get(stats, "greedy", "agents", agent, "success_rate") or {}
    return {
        "pair": None if found is None else "/".join(found[1]),
        "primary_failed": _get(stats, "primary", "failed", agent),
        "primary_out_of": _get(stats, "primary", "out_of"),
        "decided_by": _get(pair, "primary", "decided_by"),
        "mcnemar_p": _get(pair, "primary", "mcnemar", "p"),
        "fisher_p": _get(pair, "primary", "fisher", "p"),
        "boschloo_p": _get(pair, "primary", "boschloo", "p"),
        "failure_rate_diff": _get(pair, "primary", "rate_difference", "difference"),
        "failure_rate_diff_lo": _get(pair, "primary", "rate_difference", "ci_low"),
        "failure_rate_diff_hi": _get(pair, "primary", "rate_difference", "ci_high"),
        "never_learned": _get(stats, "never_learned", "count", agent),
        "collapsed": _get(stats, "collapsed", "count", agent),
        "episodes_to_success_median": _get(stats, "time_to_success", "agents", agent, "median_episodes"),
        "seeds_reached": _get(stats, "time_to_success", "agents", agent, "events"),
        "log_rank_p": _get(pair, "log_rank", "p"),
        "greedy_success": greedy.get("mean"),
        "greedy_success_lo": greedy.get("ci_low"),
        "greedy_success_hi": greedy.get("ci_high"),
        "paper_t": _get(pair, "ttest", "t"),
        "paper_p": _get(pair, "ttest", "p"),
    }


def criteria(results: list[PointResult]) -> dict:
    """The endpoints' definitions as the first report that has them states them, else
    the study's plan."""
    out = {
        "primary": "a seed fails when its success rate over its last 100 episodes is below 0.5 (training "
                   "episodes, with exploration noise)",
        "secondary": "episodes until a seed's success rate over a full window of 100 episodes first reaches "
                     "0.5; seeds that never reach it are right-censored at the end of the run",
    }
    for key, path in (("primary", ("primary", "definition")), ("secondary", ("time_to_success", "definition"))):
        for r in results:
            said = _get(r.stats or {}, *path)
            if isinstance(said, str):
                out[key] = said
                break
    return out


def run_time(run_dirs) -> tuple[float | None, list[str]]:
    """(wall seconds summed over ``run_dirs``' run_info.json, None if one lacks it; the
    devices that ran them, each named once)."""
    total, devices = 0.0, []
    for d in run_dirs:
        info = run_files.read_run_info(d)
        if not info:
            total = None
            continue
        if total is not None:
            total = total + float(info.get("wall_s") or 0.0) if "wall_s" in info else None
        kinds = [s.get("device_kind") for s in info.get("segments") or []] or [info.get("device_kind")]
        devices += [k for k in kinds if k and k not in devices]
    return total, devices


# ------------------------------------------------------------------------ rows
def agent_rows(result: PointResult) -> list[dict]:
    """One comparison row per agent of the point: last-window figures from metrics.npz,
    the report's IQM and failures, the endpoint values, time and devices, and the
    point's own settings."""
    from apfjax.analysis.stats import last_window_mean

    metrics = run_files.read_metrics(result.run_dir, METRIC_NAMES) if result.metrics is None else result.metrics
    wall, devices = run_time(result.timed_dirs)
    out = []
    for a, agent in enumerate(metrics["agents"]):
        agent = str(agent)
        last = last_window_mean(metrics["env_return"][a], result.last_window)  # (seeds,)
        row = {
            "point": result.name, "agent": agent, "episodes": int(metrics["env_return"].shape[-1]),
            "seeds": int(metrics["env_return"].shape[1]),
            "last_mean": float(last.mean()), "last_std": float(last.std()),
            "success_last": float(last_window_mean(metrics["success"][a].astype(np.float32),
                                                   result.last_window).mean()),
        }
        if result.stats is not None:
            iqm = result.stats.get("iqm", {}).get(agent) or {}
            row.update(iqm=iqm.get("iqm"), iqm_lo=iqm.get("ci_low"), iqm_hi=iqm.get("ci_high"),
                       failures=result.stats.get("failures", {}).get(agent))
            row.update(endpoint_values(result.stats, agent))
        row.update(wall_s=wall, devices="; ".join(devices))
        row.update(dict(result.overrides))
        out.append(row)
    return out


# ------------------------------------------------------------------------ the endpoint table
def _num(v, spec: str = ".3g") -> str:
    return NA if v is None else format(v, spec)


def _both(a: dict, b: dict | None, cell: Callable[[dict], str]) -> str:
    """A per-agent cell: "X · APF-X", or one value for an agent without a pair (or n/a for both)."""
    if b is None:
        return cell(a)
    x, y = cell(a), cell(b)
    return NA if x == y == NA else f"{x} · {y}"


def _failed(r: dict) -> str:
    if r.get("primary_failed") is None:
        return NA
    return f"{r['primary_failed']}/{r['primary_out_of'] if r.get('primary_out_of') is not None else r['seeds']}"


def _to_success(r: dict) -> str:
    """The Kaplan-Meier median and how many seeds reached the threshold."""
    if r.get("seeds_reached") is None:
        return NA
    median = "not reached" if r.get("episodes_to_success_median") is None else f"{r['episodes_to_success_median']:.0f}"
    return f"{median} ({r['seeds_reached']}/{r['seeds']})"


def _interval(v, lo, hi, spec: str) -> str:
    if v is None:
        return NA
    return format(v, spec) + ("" if lo is None else f" [{format(lo, spec)}, {format(hi, spec)}]")


def _split(r: dict) -> str:
    nl, col = r.get("never_learned"), r.get("collapsed")
    return NA if nl is None and col is None else f"{_num(nl, 'd')}/{_num(col, 'd')}"


def _greedy(r: dict) -> str:
    if r.get("greedy_success") is None:
        return NA
    ci = "" if r.get("greedy_success_lo") is None else \
        f" [{100 * r['greedy_success_lo']:.0f}, {100 * r['greedy_success_hi']:.0f}]"
    return f"{100 * r['greedy_success']:.0f}%{ci}"


def _paper(r: dict) -> str:
    if r.get("paper_t") is None:
        return NA
    return f"t = {r['paper_t']:.3g}, p = {r['paper_p']:.2g}"  # as the paper reports it


def _decides(r: dict, test: str) -> str:
    """A mark on the p-value of the test that decides the point's primary endpoint."""
    return " (decides)" if r.get("decided_by") == test and r.get(f"{test}_p") is not None else ""


def _wall(r: dict) -> str:
    return NA if r.get("wall_s") is None else f"{r['wall_s']:.0f} s"


# (header, cell(row of X, row of APF-X or None)): the endpoint table's columns, in order
ENDPOINT_COLUMNS: list[tuple[str, Callable[[dict, dict | None], str]]] = [
    ("point", lambda a, b: a["point"]),
    ("agents", lambda a, b: _both(a, b, lambda r: r["agent"])),
    ("seeds per agent", lambda a, b: str(a["seeds"])),
    ("failed seeds (primary)", lambda a, b: _both(a, b, _failed)),
    ("McNemar p", lambda a, b: _num(a.get("mcnemar_p"), ".2g") + _decides(a, "mcnemar")),
    ("Fisher p", lambda a, b: _num(a.get("fisher_p"), ".2g") + _decides(a, "fisher")),
    ("Boschloo p", lambda a, b: _num(a.get("boschloo_p"), ".2g")),
    ("failure rate APF-X − X [95% CI]",
     lambda a, b: _interval(a.get("failure_rate_diff"), a.get("failure_rate_diff_lo"), a.get("failure_rate_diff_hi"),
                            "+.2f")),
    ("episodes to success, median (seeds reached; secondary)", lambda a, b: _both(a, b, _to_success)),
    ("log-rank p", lambda a, b: _num(a.get("log_rank_p"), ".2g")),
    ("never learned / collapsed", lambda a, b: _both(a, b, _split)),
    ("greedy success [95% CI]", lambda a, b: _both(a, b, _greedy)),
    ("the paper's t-test (per-episode curves)", lambda a, b: _paper(a)),
    ("wall time", lambda a, b: _wall(a)),
    ("device", lambda a, b: a.get("devices") or NA),
]


def _pairs(rows: list[dict]) -> list[tuple[dict, dict | None]]:
    """Each point's rows as (X, APF-X) pairs, in order; an agent without a pair alone."""
    out, used = [], set()
    for i, r in enumerate(rows):
        if i in used:
            continue
        partner = None
        names = (r.get("pair") or "").split("/")
        if len(names) == 2 and r["agent"] == names[0]:
            for j in range(i + 1, len(rows)):
                if rows[j]["point"] == r["point"] and rows[j]["agent"] == names[1]:
                    partner = j
                    break
        used.add(i)
        if partner is not None:
            used.add(partner)
        out.append((r, None if partner is None else rows[partner]))
    return out


def endpoint_table(rows: list[dict], definitions: dict) -> list[str]:
    """The endpoint table's markdown lines."""
    md = ["## Endpoints", "",
          "Cells with two values give X · APF-X. Primary endpoint: " + definitions["primary"] + "; McNemar's "
          "exact test on the seed pairs (both agents of a seed start from the same key), and Fisher's and "
          "Boschloo's exact tests of the two failure counts, all two-sided; the one marked (decides) is the "
          "point's report.primary_test, the others secondary; Newcombe's interval of the difference. Secondary endpoint: "
          + definitions["secondary"] + "; log-rank test, Kaplan-Meier median. Never learned / collapsed: failed seeds "
          "that never reached the threshold / reached it and fell back. Greedy success: the final policies "
          "without exploration. The paper's t-test compares the seed-averaged per-episode curves, as the paper "
          f"does; it is not an endpoint here. {NA}: the point's report holds no such statistic. Wall time: "
          "compile, training and the greedy evaluation (run_info.json's wall_s), summed over a point's parts; "
          "points that trained in one call each show that call's time.", "",
          "| " + " | ".join(h for h, _ in ENDPOINT_COLUMNS) + " |", "|" + "---|" * len(ENDPOINT_COLUMNS)]
    for a, b in _pairs(rows):
        md.append("| " + " | ".join(cell(a, b) for _, cell in ENDPOINT_COLUMNS) + " |")
    return md


# ------------------------------------------------------------------------ the confirmatory hypotheses
def confirmatory_plan(section, seeds: Mapping[str, int]) -> dict | None:
    """The ``confirmatory`` section (checked by ``sweep_file.check_confirmatory``) with
    its defaults, each hypothesis labelled H1, H2, ... in order and given its point's
    seeds per agent (``seeds``: point name -> train.seeds); None without the section."""
    if section is None:
        return None
    return {"family_alpha": float(section.get("family_alpha", 0.05)), "correction": "holm",
            "hypotheses": [{"label": f"H{i + 1}", "point": h["point"], "states": h["states"],
                            "seeds": seeds.get(h["point"])} for i, h in enumerate(section["hypotheses"])]}


def _decisive_row(rows: list[dict], point: str) -> dict | None:
    """The X row of ``point``'s (first) pair, which carries the pair's tests."""
    for r in rows:
        if r["point"] == point and r.get("pair") and r["agent"] == r["pair"].split("/")[0]:
            return r
    return None


def holm_decisions(plan: dict, rows: list[dict]) -> list[dict]:
    """Each hypothesis of ``plan`` (``confirmatory_plan``) with its point's primary p-value
    (the test its report names in ``decided_by``), and Holm's step-down at
    ``family_alpha`` once every hypothesis has one: ``level`` (the level its p is tested
    at), ``adjusted`` (Holm's adjusted p), ``rejected``; all None while one is missing.
    ``power``: McNemar's exact power for the pre-specified failure rates at the point's
    seeds, at the first step's level (family_alpha / m) and at family_alpha, by exact
    enumeration under independent arms (a lower bound)."""
    from apfjax.analysis import stats
    from apfjax.analysis.endpoints import PRESPECIFIED_RATES

    alpha, m = plan["family_alpha"], len(plan["hypotheses"])
    out = []
    for h in plan["hypotheses"]:
        row = _decisive_row(rows, h["point"])
        test = (row or {}).get("decided_by")
        p = None if row is None or test is None else row.get(f"{test}_p")
        seeds = (row or {}).get("seeds") or h["seeds"]
        power = None if not seeds else {
            "first_step": stats.mcnemar_exact_power(*PRESPECIFIED_RATES, seeds, alpha / m),
            "family_alpha": stats.mcnemar_exact_power(*PRESPECIFIED_RATES, seeds, alpha)}
        out.append({**h, "seeds": seeds, "test": test, "p": p, "difference": (row or {}).get("failure_rate_diff"),
                    "level": None, "adjusted": None, "rejected": None, "power": power})
    if all(e["p"] is not None for e in out):
        holm = stats.holm([e["p"] for e in out], alpha)
        for e, level, adjusted, rejected in zip(out, holm["levels"], holm["adjusted"], holm["reject"]):
            e.update(level=level, adjusted=adjusted, rejected=rejected)
    return out


def _decision(e: dict) -> str:
    if e["p"] is None:
        return "pending: no result yet"
    if e["rejected"] is None:
        return "pending: waits for every hypothesis's result"
    if not e["rejected"]:
        return "not rejected"
    more = "less" if (e["difference"] or 0) < 0 else "more"
    return f"rejected: APF-X fails {more} often than X"


def confirmatory_lines(plan: dict, rows: list[dict]) -> list[str]:
    """comparison.md's section on the confirmatory hypotheses (see holm_decisions)."""
    from apfjax.analysis.endpoints import PRESPECIFIED_RATES

    entries = holm_decisions(plan, rows)
    alpha, m = plan["family_alpha"], len(entries)
    rate_a, rate_b = PRESPECIFIED_RATES
    levels = ", ".join(f"{alpha / (m - i):.3g}" for i in range(m))
    md = [f"## Confirmatory hypotheses (Holm, family-wise α = {alpha:g})", "",
          f"{' and '.join(e['label'] for e in entries)} are the co-primary hypotheses; every other point and test "
          "is exploratory. Each states that, at its point, APF-X and X fail the primary endpoint at different "
          "rates, and is tested with the test the point's report names (McNemar's exact test on the seed pairs, "
          f"two-sided, unless report.primary_test says otherwise). Holm's step-down over their {m} p-values: "
          f"taken from the smallest up, they are tested at {levels} in turn, each only if every smaller one was "
          f"rejected, so a hypothesis is rejected when its Holm-adjusted p is at most {alpha:g}. Power: McNemar's exact test for the pre-specified failure rates ({rate_a:.0%} without APF, "
          f"{rate_b:.0%} with it) at the point's seeds per agent, at the first step's level {alpha / m:.3g} and at "
          f"{alpha:g}, by exact enumeration with the agents failing independently; a lower bound, as the common "
          "keys correlate the agents' outcomes positively, which can only raise it.", "",
          "| hypothesis | point | states | seeds per agent | p (test) | Holm level | Holm-adjusted p | decision | "
          f"power at {alpha / m:.3g} · at {alpha:g} |", "|" + "---|" * 9]
    for e in entries:
        test = f" ({e['test']})" if e["test"] else ""
        power = NA if e["power"] is None else \
            f"≥ {e['power']['first_step']:.3f} · ≥ {e['power']['family_alpha']:.3f}"
        md.append(f"| {e['label']} | {e['point']} | {e['states']} | {e['seeds'] or NA} | {_num(e['p'], '.2g')}{test} | "
                  f"{_num(e['level'], '.3g')} | {_num(e['adjusted'], '.2g')} | {_decision(e)} | {power} |")
    return md + [""]


# ------------------------------------------------------------------------ files
def write_comparison(out_dir: str, rows: list[dict], notes=(), definitions: dict | None = None,
                     confirmatory: dict | None = None) -> None:
    """comparison.md, .csv and .json over ``rows`` (``agent_rows`` of each point), and
    fig_sweep.png; ``notes``: one line per point without a complete result;
    ``confirmatory``: the sweep's hypotheses (``confirmatory_plan``), whose section leads
    comparison.md."""
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    table = io.StringIO()  # csv.writer quotes what needs it: a grid point's name holds commas
    writer = csv.writer(table, lineterminator="\n")
    writer.writerow(keys)
    writer.writerows(["" if r.get(k) is None else str(r.get(k)) for k in keys] for r in rows)
    io_utils.write_text(os.path.join(out_dir, CSV), table.getvalue())

    def fmt(v):
        return "—" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))

    md = ["# Sweep comparison", ""]
    if confirmatory:
        md += confirmatory_lines(confirmatory, rows)
    md += endpoint_table(rows, definitions or criteria([]))
    head = ["point", "agent", "last-window return (mean ± std)", "IQM [95% CI]", "success", "failures"]
    md += ["", "## Final performance per agent", "",
           "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        iqm = "—" if r.get("iqm") is None else f"{r['iqm']:.2f} [{fmt(r.get('iqm_lo'))}, {fmt(r.get('iqm_hi'))}]"
        md.append(f"| {r['point']} | {r['agent']} | {r['last_mean']:.2f} ± {r['last_std']:.2f} | {iqm} | "
                  f"{100 * r['success_last']:.0f}% | {fmt(r.get('failures'))} |")
    if notes:
        md += ["", "## Points without a complete result", ""] + [f"- {n}" for n in notes]
    md += ["", f"![last-window return per point]({FIGURE})", ""]
    io_utils.write_text(os.path.join(out_dir, MARKDOWN), "\n".join(md))
    io_utils.write_json(os.path.join(out_dir, JSON), rows, default=str)
    _plot(out_dir, rows)


def _plot(out_dir: str, rows: list[dict]) -> None:
    from matplotlib.figure import Figure

    points = list(dict.fromkeys(r["point"] for r in rows))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    fig = Figure(figsize=(max(5, 1.2 * len(points) + 2), 3.6), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / max(len(agents), 1)
    for j, agent in enumerate(agents):
        sel = {r["point"]: r for r in rows if r["agent"] == agent}
        x = np.arange(len(points)) + (j - (len(agents) - 1) / 2) * width
        y = [sel[p]["last_mean"] if p in sel else np.nan for p in points]
        e = [sel[p]["last_std"] if p in sel else 0 for p in points]
        ax.errorbar(x, y, yerr=e, fmt="o", capsize=3, label=agent, color=f"C{j}")
    ax.set_xticks(np.arange(len(points)), points, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("mean env return, last window")
    if agents:
        ax.legend()
    ax.grid(alpha=0.3)
    with io_utils.atomic_path(os.path.join(out_dir, FIGURE)) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
