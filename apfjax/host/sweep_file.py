"""The sweep-file language: a YAML file of config overrides, expanded into points
(validated configs), each with its run directory's name. Pure: it reads the file and
the configs it names, and writes nothing (``host/sweep.py`` runs a sweep).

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
    confirmatory:                # the hypotheses the sweep tests (optional; check_confirmatory)
      family_alpha: 0.05         # Holm's step-down over their primary p-values
      hypotheses:
        - {point: big, states: APF-X fails at another rate than X}

Points = points × grid. A point entry's own keys are ``name``, ``config`` (a config
file relative to the sweep file, or a mapping) and ``parts``; the others are dotted
config overrides. A grid point is named by its values, ``key=value`` joined by ","
(e.g. ``cell=0.1,potential_state=tip``). Points with the same ``config.batch_key``
(they differ only in vmappable fields, see ``config.vmappable_fields``, or in what
the program does not read; their configs may come from different files) train
together in one jitted call; others in turn (``groups``). Comparing algorithms is a
grid over ``agent.algorithm``: one call per algorithm.

**Parts.** A point with ``parts: N`` (N >= 2) and S seeds per agent (its
``train.seeds``) trains as N run directories ``<point>_part<K>``: with n = ceil(S/N),
part K holds seed ids seed + K·n … seed + K·n + n − 1 (the last part the rest), i.e.
``train.seed`` + K·n and its own ``train.seeds`` (``part_config``).

``self_contained`` gives the file with every config inline and command-line
overrides in ``set``: the copy a sweep directory keeps, which expands to the same
points anywhere.
"""

from __future__ import annotations

import itertools
import os
from typing import Mapping, NamedTuple, Sequence

from apfjax import config
from apfjax.errors import UserError

SWEEP_KEYS = ("base", "seed", "set", "points", "grid", "description", "confirmatory")
POINT_KEYS = ("name", "config", "parts")  # a point entry's own keys; the others are dotted overrides
CONFIRMATORY_KEYS = ("family_alpha", "correction", "hypotheses")
HYPOTHESIS_KEYS = ("point", "states")


class Point(NamedTuple):
    """One point of a sweep: its name, its own overrides (the point entry's and its
    grid values), its validated config and how many run directories its seeds take."""

    name: str
    overrides: dict
    cfg: config.Config
    parts: int = 1  # run directories the point's seeds are split into (1: the point's own)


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
    check_confirmatory(raw.get("confirmatory"), {p.name for p in points}, path)
    return points


# ------------------------------------------------------------------------ the confirmatory hypotheses
def check_confirmatory(section, names, path: str) -> None:
    """Refuse a sweep file's ``confirmatory`` section unless it is a mapping of
    ``family_alpha`` (in (0, 1); default 0.05), ``correction`` (holm, the default) and
    ``hypotheses``: a non-empty list of {point: a point's name, states: what it tests},
    each point once. ``names``: the sweep's point names. Raises ConfigError in one line."""
    if section is None:
        return
    where = f"sweep file {path}: confirmatory"
    if not isinstance(section, Mapping):
        raise config.ConfigError(f"{where} must be a mapping with keys {list(CONFIRMATORY_KEYS)}")
    unknown = [k for k in section if k not in CONFIRMATORY_KEYS]
    if unknown:
        raise config.ConfigError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {list(CONFIRMATORY_KEYS)}")
    alpha = section.get("family_alpha", 0.05)
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) or not 0 < alpha < 1:
        raise config.ConfigError(f"{where}.family_alpha={alpha!r}; allowed: a number > 0 and < 1")
    if section.get("correction", "holm") != "holm":
        raise config.ConfigError(f"{where}.correction={section['correction']!r}; allowed: holm")
    hypotheses = section.get("hypotheses")
    if not isinstance(hypotheses, list) or not hypotheses:
        raise config.ConfigError(f"{where}.hypotheses must be a non-empty list of "
                                 "{point: NAME, states: TEXT}")
    seen = set()
    for i, h in enumerate(hypotheses):
        if not isinstance(h, Mapping) or set(h) != set(HYPOTHESIS_KEYS) or not isinstance(h["states"], str):
            raise config.ConfigError(f"{where}.hypotheses[{i}]={h!r}; allowed: a mapping "
                                     "{point: NAME, states: TEXT}")
        if h["point"] not in names or h["point"] in seen:
            what = "is named twice" if h["point"] in seen else "is not a point of the sweep"
            raise config.ConfigError(f"{where}.hypotheses[{i}].point={h['point']!r} {what}; allowed: one of "
                                     f"{sorted(names)}, each once")
        seen.add(h["point"])


def _check_directory_names(points: list[Point], path: str) -> None:
    """Refuse two points (or a point and a part) that would share a run directory."""
    owner: dict = {}
    for p in points:
        dirs = [dir_name(p.name)] + [_part_name(p, k) for k in range(p.parts) if p.parts > 1]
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
    out = {k: raw[k] for k in ("description", "confirmatory") if k in raw}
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


def dir_name(name: str) -> str:
    """A point's name as a directory name: characters other than letters, digits and
    ``-_.=+,`` become ``_``."""
    return "".join(c if c.isalnum() or c in "-_.=+," else "_" for c in name)


def _part_name(point: Point, k: int) -> str:
    return f"{dir_name(point.name)}_part{k}"


def point_dir(out_dir: str, point: Point) -> str:
    """The point's run directory: its own run, or the pooling of its parts."""
    return os.path.join(out_dir, dir_name(point.name))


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
