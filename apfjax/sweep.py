"""Reproducible sweeps: a YAML file of config overrides → one run directory per point.

Sweep file::

    base: ../paper.yaml          # config the points start from (relative to this file)
    seed: 0                      # train.seed of every point: the file fixes all seeds
    set: {train.seeds: 20}       # overrides shared by all points (optional)
    points:                      # explicit points (optional) ...
      - {name: paper_lr, agent.actor_lr: 0.01, agent.critic_lr: 0.02}
    grid:                        # ... and/or a Cartesian grid (optional)
      apf.gamma_f: [1.0, 0.99]

Points = points × grid. Points with the same ``config.batch_key`` (they differ only
in vmappable fields, see ``config.vmappable_fields``, or in what the program does
not read) train together in one jitted call; others in turn. Comparing algorithms
is a grid over ``agent.algorithm``: one call per algorithm.
"""

from __future__ import annotations

import itertools
import os
from typing import NamedTuple

import numpy as np
import yaml

from apfjax import config, io_utils

SWEEP_KEYS = ("base", "seed", "set", "points", "grid", "description")


class Point(NamedTuple):
    name: str
    overrides: dict
    cfg: config.Config


def _name(overrides: dict) -> str:
    parts = [f"{k.split('.')[-1]}={v}" for k, v in overrides.items()]
    return ",".join(parts) or "base"


def load_sweep(path: str) -> list[Point]:
    """Expand a sweep file into its points (validated configs)."""
    with open(path) as fh:
        raw = yaml.safe_load(fh) or {}
    if not isinstance(raw, dict):
        raise config.ConfigError(f"{path}: a sweep file must be a mapping")
    unknown = [k for k in raw if k not in SWEEP_KEYS]
    if unknown:
        raise config.ConfigError(f"unknown sweep key {unknown[0]!r}; allowed keys: {list(SWEEP_KEYS)}")
    if "base" not in raw:
        raise config.ConfigError(f"{path}: a sweep needs 'base: <config file>'")
    base = os.path.join(os.path.dirname(os.path.abspath(path)), raw["base"])
    shared = dict(raw.get("set") or {})
    shared["train.seed"] = int(raw.get("seed", 0))
    explicit = raw.get("points") or [{}]
    grid = raw.get("grid") or {}
    if not isinstance(grid, dict) or any(not isinstance(v, list) or not v for v in grid.values()):
        raise config.ConfigError(f"{path}: 'grid' maps dotted keys to non-empty lists")
    points, names = [], set()
    for entry in explicit:
        entry = dict(entry)
        label = entry.pop("name", None)
        for combo in itertools.product(*grid.values()):
            grid_part = dict(zip(grid.keys(), combo))
            over = {**entry, **grid_part}
            # "<label>+<grid values>", or whichever of the two exists
            parts = [x for x in (label, _name(grid_part) if grid else None) if x]
            name = "+".join(parts) or _name(over)
            if name in names:
                raise config.ConfigError(f"{path}: two points are both named {name!r}")
            names.add(name)
            points.append(Point(name, over, config.load(base, {**shared, **over})))
    return points


def groups(points: list[Point]) -> list[list[int]]:
    """Indices of points that can share one jitted call (same ``config.batch_key``)."""
    out: dict = {}
    for i, p in enumerate(points):
        out.setdefault(config.batch_key(p.cfg), []).append(i)
    return list(out.values())


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=+," else "_" for c in name)


def run_sweep(path: str, out_dir: str, *, resume: bool = False, progress: bool = True,
              n_devices: int | None = None, report: bool = True) -> list[dict]:
    """Train every point of the sweep file into ``out_dir/<point>/`` and write
    ``comparison.md``, ``comparison.csv`` and ``fig_sweep.png``. Returns the rows."""
    from apfjax import runner

    points = load_sweep(path)
    os.makedirs(out_dir, exist_ok=True)
    with open(path) as fh:
        io_utils.write_text(os.path.join(out_dir, "sweep.yaml"), fh.read())
    dirs = [os.path.join(out_dir, _safe(p.name)) for p in points]
    for g, members in enumerate(groups(points)):
        runner.train_points(
            [points[i].cfg for i in members], [dirs[i] for i in members],
            os.path.join(out_dir, "checkpoints", f"group-{g}"),
            resume=resume, progress=progress, n_devices=n_devices,
        )
    rows = []
    for p, d in zip(points, dirs):
        if report:
            from apfjax.analysis.report import write_report

            stats = write_report(d)
        rows.extend(_rows(p, d, stats if report else None))
    write_comparison(out_dir, rows)
    return rows


def _rows(point: Point, run_dir: str, stats: dict | None) -> list[dict]:
    from apfjax.analysis.stats import last_window_mean

    metrics = io_utils.load_metrics(run_dir)
    window = point.cfg.report.last_window
    out = []
    for a, agent in enumerate(metrics["agents"]):
        last = last_window_mean(metrics["env_return"][a], window)  # (seeds,)
        row = {
            "point": point.name, "agent": str(agent),
            "last_mean": float(last.mean()), "last_std": float(last.std()),
            "success_last": float(last_window_mean(metrics["success"][a].astype(np.float32), window).mean()),
        }
        if stats is not None:
            iqm = stats.get("iqm", {}).get(str(agent)) or {}
            row.update(iqm=iqm.get("iqm"), iqm_lo=iqm.get("ci_low"), iqm_hi=iqm.get("ci_high"),
                       failures=stats.get("failures", {}).get(str(agent)))
        row.update({k: v for k, v in point.overrides.items()})
        out.append(row)
    return out


def write_comparison(out_dir: str, rows: list[dict]) -> None:
    """Markdown and CSV tables across points, and a plot of last-window returns."""
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    csv_lines = [",".join(keys)] + [",".join("" if r.get(k) is None else str(r.get(k)) for k in keys) for r in rows]
    io_utils.write_text(os.path.join(out_dir, "comparison.csv"), "\n".join(csv_lines) + "\n")

    def fmt(v):
        return "—" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))

    head = ["point", "agent", "last-window return (mean ± std)", "IQM [95% CI]", "success", "failures"]
    md = ["# Sweep comparison", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        iqm = "—" if r.get("iqm") is None else f"{r['iqm']:.2f} [{fmt(r.get('iqm_lo'))}, {fmt(r.get('iqm_hi'))}]"
        md.append(f"| {r['point']} | {r['agent']} | {r['last_mean']:.2f} ± {r['last_std']:.2f} | {iqm} | "
                  f"{100 * r['success_last']:.0f}% | {fmt(r.get('failures'))} |")
    md += ["", "![last-window return per point](fig_sweep.png)", ""]
    io_utils.write_text(os.path.join(out_dir, "comparison.md"), "\n".join(md))
    io_utils.write_json(os.path.join(out_dir, "comparison.json"), rows, default=str)
    _plot(out_dir, rows)


def _plot(out_dir: str, rows: list[dict]) -> None:
    from matplotlib.figure import Figure

    points = list(dict.fromkeys(r["point"] for r in rows))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    fig = Figure(figsize=(max(5, 1.2 * len(points) + 2), 3.6), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(agents)
    for j, agent in enumerate(agents):
        sel = {r["point"]: r for r in rows if r["agent"] == agent}
        x = np.arange(len(points)) + (j - (len(agents) - 1) / 2) * width
        y = [sel[p]["last_mean"] if p in sel else np.nan for p in points]
        e = [sel[p]["last_std"] if p in sel else 0 for p in points]
        ax.errorbar(x, y, yerr=e, fmt="o", capsize=3, label=agent, color=f"C{j}")
    ax.set_xticks(np.arange(len(points)), points, rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("mean env return, last window")
    ax.legend()
    ax.grid(alpha=0.3)
    with io_utils.atomic_path(os.path.join(out_dir, "fig_sweep.png")) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
