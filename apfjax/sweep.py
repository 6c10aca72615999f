"""Reproducible sweeps: a YAML file of config overrides → one run directory per point.

Sweep file::

    base: ../paper.yaml          # config the points start from (relative to this file),
                                 # or the config itself as a mapping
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

A sweep directory holds ``sweep.yaml`` (the file made self-contained: its base
config inline, command-line overrides in ``set``, so it reruns in place or
anywhere), ``command.txt``, one run directory per point, and the comparison across
every point that has results. ``points`` selects some points; a later call (same
file and overrides) runs others into the same directory.
"""

from __future__ import annotations

import itertools
import os
from typing import NamedTuple, Sequence

import numpy as np

from apfjax import config, io_utils, provenance, rundir
from apfjax.errors import UserError

SWEEP_KEYS = ("base", "seed", "set", "points", "grid", "description")


class Point(NamedTuple):
    name: str
    overrides: dict
    cfg: config.Config


def _name(overrides: dict) -> str:
    parts = [f"{k.split('.')[-1]}={v}" for k, v in overrides.items()]
    return ",".join(parts) or "base"


def read_sweep(path: str) -> dict:
    """The sweep file as a checked mapping (keys, types), not yet expanded."""
    raw = config.read_yaml_file(path, "sweep file")
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise config.ConfigError(f"sweep file {path}: must be a mapping with keys {list(SWEEP_KEYS)}")
    unknown = [k for k in raw if k not in SWEEP_KEYS]
    if unknown:
        raise config.ConfigError(f"sweep file {path}: unknown key {unknown[0]!r}; allowed keys: {list(SWEEP_KEYS)}")
    if "base" not in raw or not isinstance(raw["base"], (str, dict)):
        raise config.ConfigError(f"sweep file {path}: needs 'base:' (a config file, or a config mapping)")
    if not isinstance(raw.get("set") or {}, dict):
        raise config.ConfigError(f"sweep file {path}: 'set' maps dotted keys to values")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise config.ConfigError(f"sweep file {path}: seed={seed!r}; allowed: an integer >= 0")
    entries = raw.get("points") or [{}]
    if not isinstance(entries, list) or any(not isinstance(e, dict) for e in entries):
        raise config.ConfigError(f"sweep file {path}: 'points' is a list of mappings (dotted key: value, and 'name')")
    grid = raw.get("grid") or {}
    if not isinstance(grid, dict) or any(not isinstance(v, list) or not v for v in grid.values()):
        raise config.ConfigError(f"sweep file {path}: 'grid' maps dotted keys to non-empty lists")
    return raw


def _base(raw: dict, path: str) -> dict:
    base = raw["base"]
    if isinstance(base, dict):
        return base
    return config._read_yaml(os.path.join(os.path.dirname(os.path.abspath(path)), base))


def _varied(raw: dict) -> set:
    keys = set(raw.get("grid") or {})
    for entry in raw.get("points") or []:
        keys |= {k for k in entry if k != "name"}
    return keys


def _shared(raw: dict, overrides: dict) -> dict:
    shared = dict(raw.get("set") or {})
    shared["train.seed"] = raw.get("seed", 0)
    shared.update(overrides)
    return shared


def load_sweep(path: str, overrides: dict | None = None) -> list[Point]:
    """Expand a sweep file into its points (validated configs). ``overrides`` (dotted
    keys, as from ``--set``) apply to every point; a key the sweep varies is refused."""
    raw = read_sweep(path)
    overrides = dict(overrides or {})
    clash = sorted(set(overrides) & _varied(raw))
    if clash:
        raise config.ConfigError(f"--set {clash[0]}: the sweep {path} varies this key between points; "
                                 "allowed: keys the sweep does not vary")
    base = _base(raw, path)
    shared = _shared(raw, overrides)
    grid = raw.get("grid") or {}
    points, names = [], set()
    for entry in raw.get("points") or [{}]:
        entry = dict(entry)
        label = entry.pop("name", None)
        for combo in itertools.product(*grid.values()):
            grid_part = dict(zip(grid.keys(), combo))
            over = {**entry, **grid_part}
            # "<label>+<grid values>", or whichever of the two exists
            parts = [x for x in (label, _name(grid_part) if grid else None) if x]
            name = "+".join(str(x) for x in parts) or _name(over)
            if name in names:
                raise config.ConfigError(f"sweep file {path}: two points are both named {name!r}")
            names.add(name)
            try:
                cfg = config.from_dict(config.set_dotted(base, {**shared, **over}))
            except config.ConfigError as err:
                raise config.ConfigError(f"sweep file {path}, point {len(points)} ({name}): {err}") from None
            points.append(Point(name, over, cfg))
    return points


def self_contained(path: str, overrides: dict | None = None) -> dict:
    """The sweep file with its base config inline and ``overrides`` merged into
    ``set``: the copy a sweep directory keeps, which expands to the same points."""
    raw = read_sweep(path)
    base = _base(raw, path)
    try:
        base = config.to_dict(config.from_dict(base))
    except config.ConfigError:
        pass  # a base that is valid only with the sweep's own overrides stays as written
    out = {k: raw[k] for k in ("description",) if k in raw}
    shared = dict(raw.get("set") or {})
    shared.update({k: v for k, v in (overrides or {}).items() if k != "train.seed"})
    out.update(base=base, seed=(overrides or {}).get("train.seed", raw.get("seed", 0)))
    if shared:
        out["set"] = shared
    out.update({k: raw[k] for k in ("points", "grid") if k in raw})
    return out


def groups(points: list[Point]) -> list[list[int]]:
    """Indices of points that can share one jitted call (same ``config.batch_key``)."""
    out: dict = {}
    for i, p in enumerate(points):
        out.setdefault(config.batch_key(p.cfg), []).append(i)
    return list(out.values())


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=+," else "_" for c in name)


def parse_points(text: str | None, n: int) -> list[int] | None:
    """``"0,3"`` -> [0, 3]; None -> None (every point)."""
    if text is None:
        return None
    try:
        picked = [int(t) for t in str(text).split(",") if t.strip() != ""]
    except ValueError:
        picked = None
    if not picked or any(not 0 <= i < n for i in picked):
        raise UserError(f"--points {text}: allowed: comma-separated point numbers in 0..{n - 1}")
    return sorted(set(picked))


def _check_against_stored(out_dir: str, points: list[Point], resume: bool) -> None:
    stored_path = os.path.join(out_dir, "sweep.yaml")
    try:
        stored = load_sweep(stored_path)
    except config.ConfigError as err:
        raise UserError(f"{out_dir} holds a sweep.yaml that can't be read: {err}") from None
    if [p.name for p in stored] != [p.name for p in points]:
        raise UserError(f"{out_dir} holds another sweep: its points are {[p.name for p in stored]}, "
                        f"the requested ones {[p.name for p in points]}; choose another --out")
    for i, (old, new) in enumerate(zip(stored, points)):
        if resume:
            problems = config.resume_conflicts(old.cfg, new.cfg)
        else:
            problems = [f"{k}: {config._show(a)} -> {config._show(b)}" for k, a, b in config.differences(old.cfg, new.cfg)]
        if problems:
            allowed = "report.* and a larger train.episodes, with --resume" if resume else "none without --resume"
            raise UserError(f"{out_dir}: point {i} ({new.name}) differs from the sweep there in "
                            + "; ".join(problems) + f" (allowed to differ: {allowed})")


def run_sweep(path: str, out_dir: str, *, resume: bool = False, progress: bool = True,
              n_devices: int | None = None, report: bool = True, overrides: dict | None = None,
              points: str | Sequence[int] | None = None, argv=None) -> list[dict]:
    """Train the sweep's points (all, or the indices ``points``) into
    ``out_dir/<point>/`` and write ``comparison.md``, ``comparison.csv`` and
    ``fig_sweep.png`` over every point with results. Returns the comparison rows.

    Every check (the file, the directory, each point's directory) runs before
    anything is written; a refusal raises ``UserError`` and changes nothing."""
    import sys

    argv = list(sys.argv if argv is None else argv)
    all_points = load_sweep(path, overrides)
    copy = self_contained(path, overrides)
    picked = parse_points(points, len(all_points)) if isinstance(points, (str, type(None))) else list(points)
    picked = list(range(len(all_points))) if picked is None else picked
    rundir.check_writable(out_dir)
    has_files = os.path.isdir(out_dir) and bool(os.listdir(out_dir))
    if os.path.exists(os.path.join(out_dir, "sweep.yaml")):
        _check_against_stored(out_dir, all_points, resume)
    elif resume:
        raise UserError(f"--resume: {out_dir} holds no sweep (no sweep.yaml); allowed: a sweep directory")
    elif has_files:
        raise UserError(f"{out_dir} is not empty and holds no sweep; allowed: a new or empty directory")
    dirs = [os.path.join(out_dir, _safe(p.name)) for p in all_points]
    resumed = {}
    for i in picked:  # the file-level checks of every point first: they need no JAX
        resumed[i] = bool(rundir.checkpoint_steps(dirs[i]))
        if resumed[i] and not resume:
            raise UserError(f"sweep point {i} ({all_points[i].name}) already has results in {dirs[i]}; "
                            "pass --resume to continue it, or leave it out of --points")
        try:
            rundir.check_resume(all_points[i].cfg, dirs[i]) if resumed[i] else rundir.check_new(dirs[i])
        except UserError as err:
            raise UserError(f"sweep point {i} ({all_points[i].name}): {err}") from None
    from apfjax import runner

    plans = {}
    for i in picked:  # then read each resumed point's newest readable checkpoint
        try:
            plans[i] = runner.prepare(all_points[i].cfg, dirs[i], resumed[i])
        except UserError as err:
            raise UserError(f"sweep point {i} ({all_points[i].name}): {err}") from None

    # every check has passed: from here on, write
    os.makedirs(out_dir, exist_ok=True)
    io_utils.write_text(os.path.join(out_dir, "sweep.yaml"), _yaml_dump(copy))
    provenance.record_command(out_dir, argv, rerun=provenance.RERUN_SWEEP)
    selected = [all_points[i] for i in picked]
    for members in groups(selected):
        by_start: dict = {}
        for j in members:
            by_start.setdefault(plans[picked[j]].start, []).append(picked[j])
        for idx in by_start.values():
            todo = [plans[i] for i in idx]
            if todo[0].finished:
                for p in todo:
                    runner.finish_without_training(p, argv)
                continue
            runner.run_plans(todo, argv=argv, progress=progress, n_devices=n_devices)
    rows = []
    for i, (p, d) in enumerate(zip(all_points, dirs)):
        if not os.path.exists(os.path.join(d, "metrics.npz")):
            continue
        stats = None
        if report:
            stats = _stats(d, fresh=i in picked)
        rows.extend(_rows(p, d, stats))
    write_comparison(out_dir, rows)
    return rows


def _stats(run_dir: str, fresh: bool) -> dict:
    """The point's report statistics: recomputed for a point of this call, else read."""
    import json

    path = os.path.join(run_dir, "stats.json")
    if not fresh and os.path.exists(path):
        with open(path) as fh:
            return json.load(fh)
    from apfjax.analysis.report import write_report

    return write_report(run_dir)


def _yaml_dump(raw: dict) -> str:
    import yaml

    return yaml.safe_dump(raw, sort_keys=False)


def _rows(point: Point, run_dir: str, stats: dict | None) -> list[dict]:
    from apfjax.analysis.stats import last_window_mean

    metrics = io_utils.load_metrics(run_dir)
    window = point.cfg.report.last_window
    out = []
    for a, agent in enumerate(metrics["agents"]):
        last = last_window_mean(metrics["env_return"][a], window)  # (seeds,)
        row = {
            "point": point.name, "agent": str(agent), "episodes": int(metrics["env_return"].shape[-1]),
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
