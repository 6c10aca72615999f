"""Reproducible sweeps: a YAML file of config overrides → one run directory per point.

Sweep file::

    base: ../paper.yaml          # config the points start from (relative to this file),
                                 # or the config itself as a mapping; optional when
                                 # every point names its own config
    seed: 0                      # train.seed of every point: the file fixes all seeds
    set: {train.seeds: 20}       # overrides shared by all points (optional)
    points:                      # explicit points (optional) ...
      - {name: paper_lr, agent.actor_lr: 0.01, agent.critic_lr: 0.02}
      - {name: td3, config: ../td3.yaml}          # this point's own config instead of base
      - {name: big, train.seeds: 100, parts: 3}   # 100 seeds per agent, in 3 run directories
    grid:                        # ... and/or a Cartesian grid (optional)
      apf.gamma_f: [1.0, 0.99]

Points = points × grid. A point entry's own keys are ``name``, ``config`` (a config
file relative to the sweep file, or a mapping) and ``parts``; the others are dotted
config overrides. Points with the same ``config.batch_key`` (they differ only in
vmappable fields, see ``config.vmappable_fields``, or in what the program does not
read; their configs may come from different files) train together in one jitted
call; others in turn. Comparing algorithms is a grid over ``agent.algorithm``: one
call per algorithm.

**Parts.** A point with ``parts: N`` (N >= 2) and S seeds per agent (its
``train.seeds``) trains as N run directories ``<point>_part<K>``: with n = ceil(S/N),
part K holds seed ids seed + K·n … seed + K·n + n − 1 (the last part the rest), i.e.
``train.seed`` + K·n and its own ``train.seeds``. Each is a normal run directory
(resumable, with its own ``command.txt``). ``--part K`` trains part K of the selected
points, so that one command is one bounded call; without it a parts point trains its
parts one call after another. Once every part has finished, the parts are pooled
(``pooling.pool``, as ``report A B --out POOLED``) into ``<point>/``, by the sweep
command that finished the last one or by ``report`` on the sweep directory; that
directory is the point's result. A part gets no report of its own (``report
DIR/<point>_part<K>`` writes one), so that no part is read as the point. Runs depend only on their seed id, so on one device
the pooled point has the unsplit point's numbers (up to last-bit rounding that can
depend on the batch size, see docs/design.md, Determinism).

A sweep directory holds ``sweep.yaml`` (the file made self-contained: every config
inline, command-line overrides in ``set``, so it reruns in place or anywhere),
``command.txt``, one run directory per point (or per part, plus the pooled one), and
the comparison (``apfjax.host.comparison``) across every point with a complete result.
``points`` selects some points; a later call (same file and overrides) runs others
into the same directory.
"""

from __future__ import annotations

import itertools
import os
import shutil
from typing import NamedTuple, Sequence

import numpy as np

from apfjax import io_utils
from apfjax.host import comparison, provenance, rundir
from apfjax.host.progress import say
from apfjax import config
from apfjax.host.comparison import write_comparison  # noqa: F401  (the sweep's table writer, re-exported)
from apfjax.errors import Interrupted, TrainingDiverged, UserError

SWEEP_KEYS = ("base", "seed", "set", "points", "grid", "description")
POINT_KEYS = ("name", "config", "parts")  # a point entry's own keys; the others are dotted overrides


class Point(NamedTuple):
    name: str
    overrides: dict
    cfg: config.Config
    parts: int = 1  # run directories the point's seeds are split into (1: the point's own)


class Unit(NamedTuple):
    """One run directory to train: a point, or one part of a point."""

    point: int  # index into the sweep's points
    part: int | None  # None for a point that is not split
    cfg: config.Config
    dir: str


def _name(overrides: dict) -> str:
    parts = [f"{k.split('.')[-1]}={v}" for k, v in overrides.items()]
    return ",".join(parts) or "base"


def read_sweep(path: str, has_base: bool = False) -> dict:
    """The sweep file as a checked mapping (keys, types), not yet expanded
    (``has_base``: a ``--config`` stands in for ``base:``)."""
    raw = config.read_yaml_file(path, "sweep file")
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise config.ConfigError(f"sweep file {path}: must be a mapping with keys {list(SWEEP_KEYS)}")
    unknown = [k for k in raw if k not in SWEEP_KEYS]
    if unknown:
        raise config.ConfigError(f"sweep file {path}: unknown key {unknown[0]!r}; allowed keys: {list(SWEEP_KEYS)}")
    if not isinstance(raw.get("set") or {}, dict):
        raise config.ConfigError(f"sweep file {path}: 'set' maps dotted keys to values")
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise config.ConfigError(f"sweep file {path}: seed={seed!r}; allowed: an integer >= 0")
    entries = raw.get("points") or [{}]
    if not isinstance(entries, list) or any(not isinstance(e, dict) for e in entries):
        raise config.ConfigError(f"sweep file {path}: 'points' is a list of mappings (dotted key: value, and "
                                 f"the point's own keys {list(POINT_KEYS)})")
    for i, entry in enumerate(entries):
        where = f"sweep file {path}, point entry {i}"
        if "config" in entry and not isinstance(entry["config"], (str, dict)):
            raise config.ConfigError(f"{where}: config={entry['config']!r}; allowed: a config file (relative to "
                                     "the sweep file) or a config mapping")
        parts = entry.get("parts", 1)
        if isinstance(parts, bool) or not isinstance(parts, int) or parts < 1:
            raise config.ConfigError(f"{where}: parts={parts!r}; allowed: an integer >= 1")
    if "base" in raw and not isinstance(raw["base"], (str, dict)):
        raise config.ConfigError(f"sweep file {path}: base={raw['base']!r}; allowed: a config file or a mapping")
    if "base" not in raw and not has_base and not all("config" in e for e in entries):
        raise config.ConfigError(f"sweep file {path}: needs 'base:' (a config file, or a config mapping), "
                                 "unless every point names its own 'config:'")
    grid = raw.get("grid") or {}
    if not isinstance(grid, dict) or any(not isinstance(v, list) or not v for v in grid.values()):
        raise config.ConfigError(f"sweep file {path}: 'grid' maps dotted keys to non-empty lists")
    return raw


def _config_mapping(source, path: str) -> dict:
    """A ``base`` or point ``config`` value: the mapping itself, or the file it names
    (relative to the sweep file ``path``) read with its ``extends``."""
    if isinstance(source, dict):
        return source
    return config.read_mapping(os.path.join(os.path.dirname(os.path.abspath(path)), source))


def _base(raw: dict, path: str, base: str | None = None) -> dict | None:
    """The config the points start from: the file ``base`` (``--config``: a path, or a
    shipped preset's name; it replaces the sweep file's ``base:``), else ``base:``."""
    if base is not None:
        from apfjax.config import presets

        return config.read_mapping(presets.find_config(base))
    return _config_mapping(raw["base"], path) if "base" in raw else None


def _varied(raw: dict) -> set:
    keys = set(raw.get("grid") or {})
    for entry in raw.get("points") or []:
        keys |= {k for k in entry if k not in POINT_KEYS}
    return keys


def _shared(raw: dict, overrides: dict) -> dict:
    shared = dict(raw.get("set") or {})
    shared["train.seed"] = raw.get("seed", 0)
    shared.update(overrides)
    return shared


def part_range(seeds: int, parts: int, k: int) -> tuple[int, int]:
    """(first seed index, number of seeds) of part ``k`` when ``seeds`` seeds are split
    into ``parts`` parts of n = ceil(seeds / parts), the last one holding the rest."""
    n = -(-seeds // parts)
    first = k * n
    return first, min(n, seeds - first)


def part_config(point: Point, k: int) -> config.Config:
    """The config of part ``k`` of ``point``: its seed ids as ``train.seed``/``train.seeds``."""
    first, count = part_range(point.cfg.train.seeds, point.parts, k)
    return point.cfg.replace(**{"train.seed": point.cfg.train.seed + first, "train.seeds": count})


def load_sweep(path: str, overrides: dict | None = None, base: str | None = None) -> list[Point]:
    """Expand a sweep file into its points (validated configs). ``overrides`` (dotted
    keys, as from ``--set``) apply to every point; a key the sweep varies is refused.
    ``base`` (``--config``): a config file in place of the sweep file's ``base:``;
    points that name their own ``config:`` keep it."""
    raw = read_sweep(path, has_base=base is not None)
    overrides = dict(overrides or {})
    clash = sorted(set(overrides) & _varied(raw))
    if clash:
        raise config.ConfigError(f"--set {clash[0]}: the sweep {path} varies this key between points; "
                                 "allowed: keys the sweep does not vary")
    base = _base(raw, path, base)
    shared = _shared(raw, overrides)
    grid = raw.get("grid") or {}
    points, names = [], set()
    for entry in raw.get("points") or [{}]:
        entry = dict(entry)
        label = entry.pop("name", None)
        parts = entry.pop("parts", 1)
        own = entry.pop("config", None)
        try:
            start = base if own is None else _config_mapping(own, path)
        except config.ConfigError as err:
            raise config.ConfigError(f"sweep file {path}, point {label or len(points)}: {err}") from None
        for combo in itertools.product(*grid.values()):
            grid_part = dict(zip(grid.keys(), combo))
            over = {**entry, **grid_part}
            # "<label>+<grid values>", or whichever of the two exists
            pieces = [x for x in (label, _name(grid_part) if grid else None) if x]
            name = "+".join(str(x) for x in pieces) or _name(over)
            if name in names:
                raise config.ConfigError(f"sweep file {path}: two points are both named {name!r}")
            names.add(name)
            where = f"sweep file {path}, point {len(points)} ({name})"
            try:
                cfg = config.from_dict(config.set_dotted(start, {**shared, **over}))
            except config.ConfigError as err:
                raise config.ConfigError(f"{where}: {err}") from None
            seeds = cfg.train.seeds
            if parts > 1 and part_range(seeds, parts, parts - 1)[1] < 1:
                raise config.ConfigError(f"{where}: parts: {parts} leaves the last part without seeds "
                                         f"(train.seeds={seeds}, ceil({seeds}/{parts}) per part); allowed: "
                                         f"parts from 1 to {seeds} for which (parts - 1) x ceil(seeds / parts) "
                                         "< seeds")
            points.append(Point(name, over, cfg, parts))
    _check_directory_names(points, path)
    return points


def _check_directory_names(points: list[Point], path: str) -> None:
    """Refuse two points (or a point and a part) that would share a run directory."""
    owner: dict = {}
    for p in points:
        dirs = [_safe(p.name)] + [_part_name(p, k) for k in range(p.parts) if p.parts > 1]
        for d in dirs:
            if d in owner:
                raise config.ConfigError(f"sweep file {path}: points {owner[d]!r} and {p.name!r} would both "
                                         f"write the directory {d!r}; allowed: names that differ as directories")
            owner[d] = p.name


def self_contained(path: str, overrides: dict | None = None, base: str | None = None) -> dict:
    """The sweep file with every config inline (``base`` (or the ``base`` file given)
    and each point's ``config``) and ``overrides`` merged into ``set``: the copy a
    sweep directory keeps, which expands to the same points."""
    raw = read_sweep(path, has_base=base is not None)
    out = {k: raw[k] for k in ("description",) if k in raw}
    if "base" in raw or base is not None:
        out["base"] = _resolved(_base(raw, path, base))
    shared = dict(raw.get("set") or {})
    shared.update({k: v for k, v in (overrides or {}).items() if k != "train.seed"})
    out["seed"] = (overrides or {}).get("train.seed", raw.get("seed", 0))
    if shared:
        out["set"] = shared
    if "points" in raw:
        out["points"] = [dict(e, config=_resolved(_config_mapping(e["config"], path))) if "config" in e else e
                         for e in raw["points"]]
    if "grid" in raw:
        out["grid"] = raw["grid"]
    return out


def _resolved(mapping: dict) -> dict:
    """A config mapping with every field stated (defaults included), or as written when
    it is valid only with the sweep's own overrides."""
    try:
        return config.to_dict(config.from_dict(mapping))
    except config.ConfigError:
        return mapping


def groups(points: list[Point]) -> list[list[int]]:
    """Indices of points that can share one jitted call (same ``config.batch_key``)."""
    out: dict = {}
    for i, p in enumerate(points):
        out.setdefault(config.batch_key(p.cfg), []).append(i)
    return list(out.values())


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_.=+," else "_" for c in name)


def _part_name(point: Point, k: int) -> str:
    return f"{_safe(point.name)}_part{k}"


def point_dir(out_dir: str, point: Point) -> str:
    """The point's run directory: its own run, or the pooling of its parts."""
    return os.path.join(out_dir, _safe(point.name))


def part_dir(out_dir: str, point: Point, k: int) -> str:
    return os.path.join(out_dir, _part_name(point, k))


def parse_points(text: str | None, names: int | Sequence[str]) -> list[int] | None:
    """``"0,3"`` or ``"paper,td3"`` (point names, numbers or both) -> their indices in
    the sweep's order; None -> None (every point). ``names``: the points' names (or
    their number, for indices only). A grid point's name may hold commas: the longest
    run of comma-separated words that is a name counts as one. A point given twice,
    an unknown name or a number out of range raises ``UserError``."""
    if text is None:
        return None
    names = [None] * names if isinstance(names, int) else list(names)
    index = {n: i for i, n in enumerate(names) if n is not None}
    shown = f"; names: {', '.join(n for n in names if n is not None)}" if index else ""
    allowed = f"allowed: comma-separated point numbers in 0..{len(names) - 1}{shown}"
    words = str(text).split(",")
    picked: list[int] = []
    i = 0
    while i < len(words):
        if words[i].strip() == "":
            i += 1
            continue
        hit, i_next = _match_point(words, i, index, len(names))
        if hit is None:
            raise UserError(f"--points {text}: {words[i].strip()!r} is not a point of the sweep; {allowed}")
        if hit in picked:
            raise UserError(f"--points {text}: point {hit} ({names[hit] or hit}) is given twice; "
                            "allowed: each point once")
        picked.append(hit)
        i = i_next
    if not picked:
        raise UserError(f"--points {text}: no point given; {allowed}")
    return sorted(picked)


def _match_point(words: list[str], i: int, index: dict, n: int) -> tuple[int | None, int]:
    """(point index, next word) for the point that ``words[i:]`` starts with: the
    longest run of words that is a name, else a point number; (None, i + 1) if neither."""
    for j in range(len(words), i, -1):
        word = ",".join(words[i:j]).strip()
        if word in index:
            return index[word], j
    word = words[i].strip()
    return (int(word) if word.isdigit() and int(word) < n else None), i + 1


def _check_part(part: int | None, points: list[Point], picked: list[int]) -> None:
    if part is None:
        return
    split = [p.name for p in points if p.parts > 1]
    for i in picked:
        p = points[i]
        if p.parts < 2:
            which = f"points with parts: {', '.join(split)}" if split else "none in this sweep"
            raise UserError(f"--part {part}: sweep point {i} ({p.name}) is not split into parts (no 'parts:' of "
                            f"2 or more); allowed: --part with {which}")
        if not 0 <= part < p.parts:
            raise UserError(f"--part {part}: sweep point {i} ({p.name}) has {p.parts} parts; allowed: "
                            f"--part 0..{p.parts - 1}")


def units(points: list[Point], picked: Sequence[int], part: int | None, out_dir: str) -> list[Unit]:
    """The run directories that training ``picked`` points (part ``part`` of each, or
    every part) writes, in the sweep's order."""
    out = []
    for i in picked:
        p = points[i]
        if p.parts < 2:
            out.append(Unit(i, None, p.cfg, point_dir(out_dir, p)))
            continue
        for k in ([part] if part is not None else range(p.parts)):
            out.append(Unit(i, k, part_config(p, k), part_dir(out_dir, p, k)))
    return out


def _label(points: list[Point], unit: Unit) -> str:
    part = "" if unit.part is None else f" part {unit.part}"
    return f"sweep point {unit.point} ({points[unit.point].name}){part}"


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
        if old.parts != new.parts:
            raise UserError(f"{out_dir}: point {i} ({new.name}) has parts: {old.parts} there and {new.parts} "
                            f"here; allowed: parts: {old.parts} (the parts there hold other seed ranges)")
        if resume:
            problems = config.resume_conflicts(old.cfg, new.cfg)
        else:
            problems = [f"{k}: {config.show(a)} -> {config.show(b)}" for k, a, b in config.differences(old.cfg, new.cfg)]
        if problems:
            allowed = f"{config.RESUME_ALLOWED}, with --resume" if resume else "none without --resume"
            raise UserError(f"{out_dir}: point {i} ({new.name}) differs from the sweep there in "
                            + "; ".join(problems) + f" (allowed to differ: {allowed})")


def _check_pooled_dirs(out_dir: str, points: list[Point]) -> None:
    """A split point's own directory is its parts' pooling; refuse one holding a trained run."""
    for i, p in enumerate(points):
        if p.parts > 1 and rundir.checkpoint_steps(point_dir(out_dir, p)):
            raise UserError(f"sweep point {i} ({p.name}): {point_dir(out_dir, p)} holds a trained run (checkpoints), "
                            "where the pooled parts go; allowed: a directory without checkpoints")


def run_sweep(path: str, out_dir: str, *, resume: bool = False, progress: bool = True,
              n_devices: int | None = None, report: bool = True, overrides: dict | None = None,
              points: str | Sequence[int] | None = None, part: int | None = None, argv=None,
              base: str | None = None, before_training=None,
              tensorboard: str | None = None) -> tuple[list[dict], list[str]]:
    """Train the sweep's points (all, or ``points``: indices or a ``--points`` text;
    part ``part`` of each, or every part) into ``out_dir`` (TensorBoard event files of
    each into ``tensorboard``/<its directory's name>, if given), pool every split point whose
    parts have all finished, and write the comparison (``comparison.md``, ``.csv``,
    ``.json``, ``fig_sweep.png``) over every point with a complete result. Returns
    (the comparison rows, one per point and agent; a note on each point without a
    complete result), as ``report_sweep`` does. ``base``: a config file in place of the
    sweep file's ``base:`` (``--config``); ``before_training(configs)``: called with
    the configs about to train once every check has passed (the CLI's CPU warning).

    Every check (the file, the directory, each run directory) runs before anything is
    written; a refusal raises ``UserError`` and changes nothing. Ctrl-C raises
    ``Interrupted`` with ``checkpointed``: the run directories of this command that
    hold a checkpoint then; NaN/inf raises ``TrainingDiverged`` naming the point."""
    import sys

    argv = list(sys.argv if argv is None else argv)
    all_points = load_sweep(path, overrides, base)
    copy = self_contained(path, overrides, base)
    names = [p.name for p in all_points]
    picked = parse_points(points, names) if isinstance(points, (str, type(None))) else list(points)
    picked = list(range(len(all_points))) if picked is None else picked
    _check_part(part, all_points, picked)
    rundir.check_writable(out_dir)
    has_files = os.path.isdir(out_dir) and bool(os.listdir(out_dir))
    if os.path.exists(os.path.join(out_dir, "sweep.yaml")):
        _check_against_stored(out_dir, all_points, resume)
    elif resume:
        raise UserError(f"--resume: {out_dir} holds no sweep (no sweep.yaml); allowed: a sweep directory")
    elif has_files:
        raise UserError(f"{out_dir} is not empty and holds no sweep; allowed: a new or empty directory")
    _check_pooled_dirs(out_dir, all_points)
    todo = units(all_points, picked, part, out_dir)
    resumed = {}
    for u in todo:  # the file-level checks of every run directory first: they need no JAX
        resumed[u.dir] = bool(rundir.checkpoint_steps(u.dir))
        if resumed[u.dir] and not resume:
            raise UserError(f"{_label(all_points, u)} already has results in {u.dir}; "
                            "pass --resume to continue it, or leave it out of --points")
        try:
            rundir.check_resume(u.cfg, u.dir) if resumed[u.dir] else rundir.check_new(u.dir)
            if tensorboard is not None:
                from apfjax.host import tensorboard as tb

                tb.check_directory(_tensorboard_dir(tensorboard, u), u.cfg.agents, resumed[u.dir])
        except UserError as err:
            raise UserError(f"{_label(all_points, u)}: {err}") from None
    from apfjax.host import runner

    plans = {}
    for u in todo:  # then read each resumed directory's newest readable checkpoint
        try:
            plans[u.dir] = runner.prepare(u.cfg, u.dir, resumed[u.dir],
                                          tensorboard=_tensorboard_dir(tensorboard, u) if tensorboard else None)
        except UserError as err:
            raise UserError(f"{_label(all_points, u)}: {err}") from None

    if before_training is not None:
        before_training([plans[u.dir].cfg for u in todo if not plans[u.dir].finished])
    # every check has passed: from here on, write
    os.makedirs(out_dir, exist_ok=True)
    io_utils.write_text(os.path.join(out_dir, "sweep.yaml"), _yaml_dump(copy))
    provenance.record_command(out_dir, argv, rerun=provenance.RERUN_SWEEP)
    try:
        _train_units(todo, plans, all_points, argv, progress, n_devices)
    except Interrupted as stop:
        stop.checkpointed = [u.dir for u in todo if rundir.checkpoint_steps(u.dir)]
        raise
    trained = {u.point for u in todo}
    return _compare(all_points, out_dir, argv, fresh=trained if report else set(), report=report)


def _train_units(todo: list[Unit], plans: dict, all_points: list[Point], argv, progress: bool,
                 n_devices: int | None) -> None:
    """Train the run directories ``todo`` (their ``plans``), batch after batch."""
    from apfjax.host import runner

    for batch in _batches(todo):
        by_start: dict = {}
        for u in batch:
            by_start.setdefault(plans[u.dir].start, []).append(plans[u.dir])
        for same_start in by_start.values():
            if same_start[0].finished:
                for plan in same_start:
                    runner.finish_without_training(plan, argv)
                continue
            try:
                runner.run_plans(same_start, argv=argv, progress=progress, n_devices=n_devices)
            except TrainingDiverged as err:  # the sweep stops here, naming the point
                unit = next(u for u in batch if u.dir == err.out)
                raise TrainingDiverged(f"{_label(all_points, unit)}: {err}", err.out) from None


def _tensorboard_dir(tensorboard: str, unit: Unit) -> str:
    """Where a unit's event files go under the sweep's ``--tensorboard`` directory."""
    return os.path.join(tensorboard, os.path.basename(unit.dir))


def _batches(todo: list[Unit]) -> list[list[Unit]]:
    """Units that train in one call: the same ``config.batch_key`` and the same part
    number, so that the parts of one point always train in turn."""
    out: dict = {}
    for u in todo:
        out.setdefault((config.batch_key(u.cfg), u.part), []).append(u)
    return list(out.values())


def report_sweep(out_dir: str, argv=None) -> tuple[list[dict], list[str]]:
    """``report`` on a sweep directory: pool every split point whose parts have all
    finished (again if a part changed), rewrite the report of every point with a
    complete result and the comparison. Returns (comparison rows, notes on the points
    without a complete result)."""
    import sys

    argv = list(sys.argv if argv is None else argv)
    try:
        points = load_sweep(os.path.join(out_dir, "sweep.yaml"))
    except config.ConfigError as err:
        raise UserError(f"{out_dir} holds a sweep.yaml that can't be read: {err}") from None
    rundir.check_writable(out_dir)
    _check_pooled_dirs(out_dir, points)
    provenance.record_command(out_dir, argv, rerun=provenance.RERUN_SWEEP)
    return _compare(points, out_dir, argv, fresh=set(range(len(points))), report=True)


def is_sweep_dir(path: str) -> bool:
    """A sweep directory: it holds sweep.yaml and is not itself a run directory."""
    return os.path.isfile(os.path.join(path, "sweep.yaml")) and not os.path.exists(os.path.join(path, "metrics.npz"))


# ------------------------------------------------------------------------ parts and pooling
def part_states(out_dir: str, point: Point) -> list[str]:
    """Per part of ``point``: "done" (all its episodes), "missing" (no metrics yet) or
    "unfinished (E of N episodes)"."""
    out = []
    for k in range(point.parts):
        path = os.path.join(part_dir(out_dir, point, k), "metrics.npz")
        if not os.path.exists(path):
            out.append("missing")
            continue
        with np.load(path) as npz:
            done = npz["env_return"].shape[-1]
        total = point.cfg.train.episodes
        out.append("done" if done >= total else f"unfinished ({done} of {total} episodes)")
    return out


def _missing_note(point: Point, states: list[str]) -> str:
    missing = [k for k, s in enumerate(states) if s == "missing"]
    unfinished = [(k, s) for k, s in enumerate(states) if s.startswith("unfinished")]
    done = [k for k, s in enumerate(states) if s == "done"]
    said = []
    if missing:
        said.append(f"part{'s' if len(missing) > 1 else ''} {', '.join(map(str, missing))} of {point.parts} missing")
    said += [f"part {k} of {point.parts} {s}" for k, s in unfinished]
    if done:
        alone = f"part{'s' if len(done) > 1 else ''} {', '.join(map(str, done))} alone {'are' if len(done) > 1 else 'is'}"
        said.append(f"{alone} not reported as the point")
    return f"{point.name}: " + "; ".join(said)


def incomplete(point: Point, out_dir: str) -> str | None:
    """Why ``point`` has no complete result in ``out_dir`` (one line), or None if it has
    one: its own run directory with metrics, or every part finished."""
    if point.parts < 2:
        has = os.path.exists(os.path.join(point_dir(out_dir, point), "metrics.npz"))
        return None if has else f"{point.name}: not run"
    states = part_states(out_dir, point)
    return None if all(s == "done" for s in states) else _missing_note(point, states)


def _pooled_is_current(dest: str, parts: list[str], point_cfg: config.Config) -> bool:
    """``dest`` holds the pooling of ``parts`` as they are now: the same arrays and the
    config of the whole point (the parts' config with all their seeds)."""
    if not os.path.exists(os.path.join(dest, "metrics.npz")) or not os.path.exists(os.path.join(dest, "config.yaml")):
        return False
    try:
        pooled_cfg = rundir.read_run_config(dest)
        first = rundir.read_run_config(parts[0])
    except config.ConfigError:
        return False
    if pooled_cfg != first.replace(**{"train.seeds": point_cfg.train.seeds}):
        return False
    pooled = io_utils.load_metrics(dest)
    pieces = [io_utils.load_metrics(d) for d in parts]
    for k in io_utils.METRIC_NAMES:
        if k not in pooled or not np.array_equal(pooled[k], np.concatenate([m[k] for m in pieces], axis=1)):
            return False
    return True


def pool_point(out_dir: str, point: Point, argv) -> dict | None:
    """Pool the finished parts of ``point`` into its own directory unless it holds
    their current pooling. Returns the new report's statistics, or None if nothing
    was pooled. The pooling is written beside the directory and then renamed, so the
    directory is the old pooling or the new one, never half of either."""
    from apfjax.host import pooling

    parts = [part_dir(out_dir, point, k) for k in range(point.parts)]
    dest = point_dir(out_dir, point)
    if _pooled_is_current(dest, parts, point.cfg):
        return None
    staging = os.path.join(out_dir, f".{_safe(point.name)}.pooling")
    shutil.rmtree(staging, ignore_errors=True)
    stats = pooling.pool(parts, staging, argv, csv=False,
                         recorded=[os.path.relpath(d, dest) for d in parts])
    if os.path.exists(dest):
        shutil.rmtree(dest)
    os.replace(staging, dest)
    return stats


def _compare(points: list[Point], out_dir: str, argv, *, fresh: set, report: bool) -> tuple[list[dict], list[str]]:
    """Pool what can be pooled, then write the comparison over every point with a
    complete result. ``fresh``: points whose report is rewritten (the others' is read)."""
    results, notes = [], []
    for i, p in enumerate(points):
        note = incomplete(p, out_dir)
        if note:
            notes.append(note)
            continue
        if p.parts > 1:
            stats = pool_point(out_dir, p, argv)
            if stats is not None:
                say(f"pooled the {p.parts} parts of {p.name} into {point_dir(out_dir, p)}")
            timed = [part_dir(out_dir, p, k) for k in range(p.parts)]
            point_fresh = i in fresh and stats is None
        else:
            stats, timed, point_fresh = None, [point_dir(out_dir, p)], i in fresh
        run_dir = point_dir(out_dir, p)
        if report and stats is None:
            stats = _stats(run_dir, fresh=point_fresh)
        results.append(comparison.PointResult(p.name, p.overrides, run_dir, timed, p.cfg.report.last_window,
                                              stats if report else None))
    rows = [row for r in results for row in comparison.agent_rows(r)]
    write_comparison(out_dir, rows, notes, comparison.criteria(results))
    return rows, notes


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
