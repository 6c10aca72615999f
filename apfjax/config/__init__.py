"""Typed, frozen experiment config: YAML loading, validation and ``--set`` overrides.

A config has its ``preset`` name and these sections: ``env``, ``agent`` (the fields
the algorithms share), one per registered algorithm (``ddpg``, ``td3``, ``sac``: that
agent's own fields, see ``apfjax.agents``), ``apf``, ``train`` and ``report``. Every
field is checked on construction: an unknown key or a bad value raises
``ConfigError`` naming the key and what is allowed.

Fields marked ``vmap=True`` are numbers that may differ between runs of one jitted
call (learning rates, γ_F, noise...). The others are static: they fix shapes or the
program's structure, so runs that differ in them need separate compiles.
"""

from __future__ import annotations

import dataclasses
import os
import re
import typing
from dataclasses import dataclass, field
from typing import Any

import yaml

from apfjax.agents import REGISTRY
from apfjax.errors import UserError
from apfjax.fields import field_problem, number_type, setting
from envs import options


class ConfigError(UserError):
    """A config key or value is not allowed."""


class Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that also reads ``1e-3``, ``1E-3`` and ``5e+2`` as floats.

    YAML 1.1 (PyYAML) needs a dot and a signed exponent for a float, so it reads
    ``1e-3`` as the string '1e-3'; YAML 1.2 and Python read it as a number."""


Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"""),
    list("-+0123456789."),
)


def yaml_load(text):
    """Parse YAML text (or a stream) with ``Loader``."""
    return yaml.load(text, Loader=Loader)


def read_yaml_file(path: str, what: str = "config file"):
    """The YAML document in ``path``; a missing file, a directory or malformed YAML
    raises ``ConfigError`` in one line (naming the file and, for YAML, the line)."""
    if not os.path.exists(path):
        raise ConfigError(f"{what} not found: {path}")
    if os.path.isdir(path):
        raise ConfigError(f"{what} {path} is a directory; allowed: a YAML file")
    try:
        with open(path) as fh:
            return yaml_load(fh)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ConfigError(f"{what} {path}: malformed YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{what} {path} can't be read: {err}") from None


# The env owns its options (``envs/options.py``): the ``env:`` section is that dataclass.
EnvConfig = options.EnvOptions


@dataclass(frozen=True)
class AgentConfig:
    """The fields the algorithms share; each one's own fields are in its section."""

    algorithm: str = setting("ddpg", choices=tuple(REGISTRY), doc="the agent; its own fields are in the section of that name")
    actor_hidden: tuple = setting((512, 512))
    critic_hidden: tuple = setting((512, 512))
    actor_lr: float = setting(0.01, vmap=True, low=0.0, low_open=True)
    critic_lr: float = setting(0.02, vmap=True, low=0.0, low_open=True)
    gamma: float = setting(0.99, vmap=True, low=0.0, high=1.0)
    tau: float = setting(0.005, vmap=True, low=0.0, high=1.0)
    batch_size: int = setting(64, low=1)
    buffer_size: int = setting(10_000, low=1)
    exploration: str = setting("epsilon_greedy", choices=("epsilon_greedy", "gaussian"),
                          doc="deterministic policies (ddpg, td3); sac samples its own policy")
    epsilon: float = setting(0.1, vmap=True, low=0.0, high=1.0, doc="epsilon_greedy: P(uniform action)")
    noise_sigma: float = setting(0.1, vmap=True, low=0.0, doc="gaussian: std added to tanh output")
    done_quirk: bool = setting(False, doc="authors: terminal = (shaped reward == 1)")
    adam: str = setting("optax", choices=("optax", "keras"),
                   doc="actor and critic Adam: optax's (eps 1e-8 added to the bias-corrected sqrt(v)) or "
                       "Keras's (eps 1e-7 added to sqrt(v) before the bias correction, as in the authors' code)")
    replay_sampling: str = setting("with_replacement", choices=("with_replacement", "without_replacement"),
                              doc="a batch's indices into the filled part: independent uniform draws, or a "
                                  "uniform subset with no repeats (the authors' code)")


@dataclass(frozen=True)
class APFConfig:
    potential_state: str = setting("tip", choices=("tip", "tip_goal"))
    cell: float = setting(0.1, low=0.0, low_open=True, doc="potential-state grid, m")
    hidden: tuple = setting((512, 256))
    lr: float = setting(0.02, vmap=True, low=0.0, low_open=True)
    gamma_f: float = setting(1.0, vmap=True, low=0.0, high=1.0)
    warmup_updates: int = setting(1, vmap=True, low=0,
                             doc="APF updates before shaping starts (with at_least, 1 = once Φ has had one update; "
                                 "0 shapes with the untrained Φ from the first episode)")
    warmup_rule: str = setting("at_least", choices=("at_least", "more_than"),
                          doc="shaping is on once APF updates >= warmup_updates (at_least) or "
                              "> warmup_updates (more_than, the authors' code)")
    queue_capacity: int = setting(2000, low=2)
    good_fraction: float = setting(0.5, vmap=True, low=0.0, high=1.0, low_open=True)
    good_batch: int = setting(32, low=1)
    bad_batch: int = setting(32, low=1)
    min_trajectories: int | str = setting(64, low=1, words=("auto",),
                                     doc="queue entries before APF updates start: a number, or auto = "
                                         "good_batch / good_fraction, per run (the authors' code: 64 at 32 / 0.5)")
    shaping: str = setting("collection", choices=("collection", "update"))
    split: str = setting("top_fraction", choices=("top_fraction", "ties_good", "exact_relabel"),
                    doc="good / bad, n = queue count x good_fraction: exactly the top floor(n) are good "
                        "(top_fraction, the paper's text); the top ceil(n) and every entry tied with the last of "
                        "them (ties_good); or exactly the top floor(n), a drawn bad entry tied with the last good "
                        "return relabelled good, and no update while the best return equals that of the last bad "
                        "entry of the authors' heap array (exact_relabel, the authors' code). At least 1 is good")
    adam: str = setting("optax", choices=("optax", "keras"), doc="Φ's Adam form, as agent.adam")


@dataclass(frozen=True)
class TrainConfig:
    apf: tuple = setting((False, True), doc="APF off / on, one agent each, in run order: [false, true] trains "
                                       "<algorithm> and apf_<algorithm>")
    seeds: int = setting(20, low=1)
    seed: int = setting(0, vmap=True, low=0, doc="first seed id: seed i has id seed+i and key fold_in(PRNGKey(0), id)")
    episodes: int = setting(2000, low=1)
    chunk_episodes: int = setting(100, low=1, doc="episodes per jitted call (and per checkpoint)")
    keep_checkpoints: int = setting(2, low=1, doc="newest checkpoints kept on disk (one per chunk; older ones are "
                                                 "deleted); more let render, export and evaluate --checkpoint "
                                                 "look at policies mid-training; may change on --resume")
    compaction: tuple = setting((), doc="sub-batch sizes, each a fraction f in (0, 1) of the batch (ceil(f x batch) "
                                   "runs) or a run count k >= 1: once the runs still in their episode fit in "
                                   "one, the episode goes on with a gathered sub-batch of that size (fewer masked "
                                   "updates; the same numbers up to last-bit rounding, see compaction.py); "
                                   "[] = off")
    adam_layout: str = setting("leaves", choices=("leaves", "flat"),
                          doc="the agents' Adam moments and Polyak targets as trees like the parameters, updated "
                              "leaf by leaf (leaves), or as one vector per network updated in one pass (flat): "
                              "the same formulas, fewer kernels, the last bit may differ (see optim.py)")
    matmul_precision: str = setting("highest", choices=("highest", "tensorfloat32", "default"),
                               doc="GPU matmuls: highest = full fp32 (the authors' GPU, a 2080 Ti, has no tf32), "
                                   "or tensorfloat32 (tf32: faster on Ampere and later, about 10 mantissa bits); "
                                   "the CPU computes fp32 either way")


@dataclass(frozen=True)
class ReportConfig:
    smooth_window: int = setting(100, low=1)
    last_window: int = setting(100, low=1)
    failure_threshold: float = setting(-20.0, doc="a seed fails if its last-window mean return is below this")
    ttest_on: str = setting("raw", choices=("raw", "smoothed"),
                            doc="what the paper's t-test (a comparison with the paper, not a test of the "
                                "study) compares: the seed-averaged per-episode env return, raw or "
                                "smoothed (each seed's trailing mean over report.smooth_window episodes), "
                                "each episode taken as one sample")
    bootstrap_samples: int = setting(2000, low=1)
    ci: float = setting(0.95, low=0.0, high=1.0, low_open=True)
    seed: int = setting(0, low=0, doc="seeds numpy's generator for every bootstrap of the report")
    auc_episodes: int = setting(500, low=1, doc="the early area under the learning curve averages episodes 0..auc_episodes-1")
    alpha: float = setting(0.05, low=0.0, high=1.0, low_open=True, doc="two-sided significance level of the power calculations")
    power: float = setting(0.8, low=0.0, high=1.0, low_open=True, doc="target power of the seeds-needed calculations")
    primary_endpoint: str = setting("failure_success", choices=("failure_success", "failure_return"),
                               doc="the report's lead statistic: failure_success, a seed fails when its last-window "
                                   "success rate is below success_threshold (pre-registered); failure_return, when its "
                                   "last-window mean return is below failure_threshold")
    success_threshold: float = setting(0.5, low=0.0, high=1.0, doc="success rate a seed must reach: below it over the last "
                                  "window is a failure; its first full smooth window at or above it ends the time to success")
    primary_test: str = setting("mcnemar", choices=("mcnemar", "fisher"),
                           doc="the test that decides the primary endpoint: mcnemar, the exact McNemar test on the "
                               "seed pairs (both agents of a seed start from the same key), or fisher, Fisher's exact "
                               "test of the two failure counts as independent samples; the other tests are reported "
                               "beside it as secondary")


SECTIONS = {
    "env": EnvConfig,
    "agent": AgentConfig,
    **{name: module.CONFIG for name, module in REGISTRY.items()},  # e.g. td3: TD3Config
    "apf": APFConfig,
    "train": TrainConfig,
    "report": ReportConfig,
}


def run_name(algorithm: str, apf_on: bool) -> str:
    """A run's agent name: ``td3`` without APF, ``apf_td3`` with it."""
    return f"apf_{algorithm}" if apf_on else algorithm


class _ConfigMethods:
    """Methods of ``Config`` (its fields, one per section, come from ``SECTIONS``)."""

    def __post_init__(self):
        for name, cls in SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"section {name!r} must be a {cls.__name__}")
            _validate_section(name, getattr(self, name))
        _validate_cross(self)

    def replace(self, **overrides: Any) -> "Config":
        """A copy with dotted-key overrides, e.g. ``replace(**{"agent.actor_lr": 1e-3})``."""
        return from_dict(set_dotted(to_dict(self), overrides))

    @property
    def own(self):
        """The section of the agent in use (``agent.algorithm``): its own fields."""
        return getattr(self, self.agent.algorithm)

    @property
    def apf_state_dim(self) -> int:
        return 3 if self.apf.potential_state == "tip" else 6

    @property
    def agents(self) -> tuple:
        """The experiment's agent (run) names in config order, e.g. ("td3", "apf_td3")."""
        return tuple(run_name(self.agent.algorithm, on) for on in self.train.apf)


Config = dataclasses.make_dataclass(
    "Config",
    [("preset", str, field(default="paper"))] + [(n, cls, field(default_factory=cls)) for n, cls in SECTIONS.items()],
    bases=(_ConfigMethods,),
    frozen=True,
)
Config.__module__ = __name__
Config.__doc__ = "The whole experiment config: ``preset`` plus one frozen dataclass per section of ``SECTIONS``."


# -------------------------------------------------------------------- validation
def _validate_section(section: str, obj) -> None:
    for f in dataclasses.fields(obj):
        key, value = f"{section}.{f.name}", getattr(obj, f.name)
        problem = field_problem(key, value, f)
        if problem:
            raise ConfigError(problem)
        if number_type(f) == "tuple":
            _check_tuple(key, value)


def compaction_schedule_ok(value) -> bool:
    """Whether ``value`` is a ``train.compaction`` schedule: fractions in (0, 1) and/or
    run counts (integers >= 1), each kind strictly decreasing (() is no compaction)."""
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    fractions = [v for v in value if numbers and not isinstance(v, int) and 0 < v < 1]
    counts = [v for v in value if numbers and isinstance(v, int) and v >= 1]
    decreasing = all(b < a for kind in (fractions, counts) for a, b in zip(kind, kind[1:]))
    return len(fractions) + len(counts) == len(value) and decreasing


def _check_tuple(key: str, value: tuple) -> None:
    if key == "train.compaction":
        if not compaction_schedule_ok(value):
            raise ConfigError(f"{key}={list(value)!r} must be a list of fractions in (0, 1) and/or run counts "
                              "(integers >= 1), each kind strictly decreasing, e.g. [0.5, 0.25] or [16, 4], "
                              "or [] for no compaction")
    elif key == "train.apf":
        if not value or any(not isinstance(v, bool) for v in value) or len(set(value)) != len(value):
            raise ConfigError(f"{key}={list(value)!r} must be [false, true], [true, false], [false] or [true] "
                              "(APF off / on per agent)")
    elif not value or any(isinstance(v, bool) or not isinstance(v, int) or v < 1 for v in value):
        raise ConfigError(f"{key}={list(value)!r} must be a non-empty list of positive ints (layer widths)")


def _validate_cross(cfg: Config) -> None:
    for name, module in REGISTRY.items():  # an agent module may check its own section
        problem = module.check(getattr(cfg, name), name) if hasattr(module, "check") else None
        if problem:
            raise ConfigError(problem)
    env_problem = options.rule_problem(cfg.env, "env.")
    if env_problem:
        raise ConfigError(env_problem)
    if cfg.apf.potential_state == "tip_goal" and cfg.env.observation not in options.OBSERVATIONS_WITH_GOAL:
        raise ConfigError(
            "apf.potential_state='tip_goal' reads the goal from the observation; "
            f"allowed env.observation for it: {list(options.OBSERVATIONS_WITH_GOAL)}"
        )
    if cfg.agent.batch_size > cfg.agent.buffer_size:
        raise ConfigError(f"agent.batch_size={cfg.agent.batch_size} must be <= agent.buffer_size={cfg.agent.buffer_size}")
    apf = cfg.apf
    if apf.min_trajectories == "auto":
        start = apf.good_batch / apf.good_fraction
        if start > apf.queue_capacity:
            raise ConfigError(f"apf.min_trajectories=auto starts at apf.good_batch / apf.good_fraction = {start:g} "
                              f"entries; it must be <= apf.queue_capacity={apf.queue_capacity}")
    elif apf.min_trajectories > apf.queue_capacity:
        raise ConfigError(f"apf.min_trajectories={apf.min_trajectories} must be <= apf.queue_capacity={apf.queue_capacity}")
    if apf.good_batch + apf.bad_batch > apf.queue_capacity:
        raise ConfigError("apf.good_batch + apf.bad_batch must be <= apf.queue_capacity")
    if cfg.train.chunk_episodes > cfg.train.episodes:
        raise ConfigError(
            f"train.chunk_episodes={cfg.train.chunk_episodes} must be <= train.episodes={cfg.train.episodes}"
        )


# -------------------------------------------------------------------- dict / YAML
def to_dict(cfg: Config) -> dict:
    """Plain nested dict (lists for tuples), as written to ``config.yaml``."""
    out: dict[str, Any] = {"preset": cfg.preset}
    for name in SECTIONS:
        section = dataclasses.asdict(getattr(cfg, name))
        out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in section.items()}
    return out


def from_dict(raw: dict) -> Config:
    """Build a Config from a nested dict; unknown keys raise ``ConfigError``."""
    if not isinstance(raw, dict):
        raise ConfigError(f"a config must be a mapping, got {type(raw).__name__}")
    allowed = ["preset", *SECTIONS]
    unknown = [k for k in raw if k not in allowed]
    if unknown:
        raise ConfigError(f"unknown config key {unknown[0]!r}; allowed top-level keys: {allowed}")
    raw = _agents_as_apf_flags(raw)
    preset = raw.get("preset", "paper")
    if not isinstance(preset, str):
        raise ConfigError(f"preset={preset!r} must be a string")
    sections = {}
    for name, cls in SECTIONS.items():
        values = raw.get(name) or {}
        if not isinstance(values, dict):
            raise ConfigError(f"section {name!r} must be a mapping")
        names = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in names:
                raise ConfigError(f"unknown config key '{name}.{key}'; allowed keys in '{name}': {names}")
        kwargs = {}
        hints = typing.get_type_hints(cls)
        for key, value in values.items():
            if hints[key] is tuple and isinstance(value, list):
                value = tuple(value)
            if hints[key] is float and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)
            if int in (hints[key], *typing.get_args(hints[key])) and isinstance(value, float) and value.is_integer():
                value = int(value)  # 5e+2 for a count
            kwargs[key] = value
        sections[name] = cls(**kwargs)
    return Config(preset=preset, **sections)


def _agents_as_apf_flags(raw: dict) -> dict:
    """Reads ``train.agents`` (run names, e.g. [ddpg, apf_ddpg]) as ``train.apf`` (APF
    off / on), so that a config naming its runs loads; the names must belong to
    ``agent.algorithm``."""
    train = raw.get("train")
    if not isinstance(train, dict) or "agents" not in train:
        return raw
    train = dict(train)
    names = train.pop("agents")
    agent = raw.get("agent")
    algorithm = agent.get("algorithm", _default("agent.algorithm")) if isinstance(agent, dict) else _default("agent.algorithm")
    allowed = [run_name(algorithm, False), run_name(algorithm, True)]
    if not isinstance(names, (list, tuple)) or not names or any(n not in allowed for n in names) or len(set(names)) != len(names):
        raise ConfigError(f"train.agents={names!r}: each entry must be one of {allowed} (agent.algorithm={algorithm!r}), "
                          "no repeats; or set train.apf, e.g. [false, true]")
    flags = [n == allowed[1] for n in names]
    if "apf" in train and list(train["apf"] or []) != flags:
        raise ConfigError(f"train.agents={list(names)!r} and train.apf={train['apf']!r} disagree; set only one of them")
    train["apf"] = flags
    return {**raw, "train": train}


def _read_yaml(path: str, seen: tuple = ()) -> dict:
    """Read a config file, resolving ``extends: other.yaml``: a path relative to the
    file, else a shipped preset's name (``smoke.yaml``, ``configs/smoke.yaml``, ``smoke``)."""
    path = os.path.abspath(path)
    if path in seen:
        raise ConfigError(f"config 'extends' loops back to {path}")
    raw = read_yaml_file(path) or {}
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a config must be a mapping")
    parent = raw.pop("extends", None)
    if parent is None:
        return raw
    if not isinstance(parent, str):
        raise ConfigError(f"{path}: extends={parent!r}; allowed: a config file or a shipped preset's name")
    beside = os.path.join(os.path.dirname(path), parent)
    if not os.path.exists(beside):
        from apfjax.config import presets

        beside = presets.shipped(parent)
        if beside is None:
            raise ConfigError(f"{path}: extends: {parent} is neither a file next to it nor a shipped preset; "
                              "allowed: a path relative to the file, or a preset name such as smoke.yaml")
    base = _read_yaml(beside, seen + (path,))
    return deep_merge(_drop_shadowed(base, raw), raw)


# ``train.agents`` (run names) and ``train.apf`` (APF flags) say the same thing: a
# layer (a file over the one it extends, or an override) that sets one of them
# replaces the other one from below.
_SAME_MEANING = {"agents": "apf", "apf": "agents"}


def _drop_shadowed(base: dict, top: dict) -> dict:
    train, top_train = base.get("train"), top.get("train")
    if not isinstance(train, dict) or not isinstance(top_train, dict):
        return base
    gone = {_SAME_MEANING[k] for k in top_train if k in _SAME_MEANING}
    return {**base, "train": {k: v for k, v in train.items() if k not in gone}}


def deep_merge(base: dict, top: dict) -> dict:
    out = dict(base)
    for key, value in top.items():
        out[key] = deep_merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def parse_overrides(pairs: list[str]) -> dict:
    """``["agent.actor_lr=1e-3", "train.seeds=2"]`` -> {dotted key: YAML-parsed value}."""
    out = {}
    for pair in pairs:
        if "=" not in pair:
            raise ConfigError(f"--set expects key=value, got {pair!r}")
        key, text = pair.split("=", 1)
        try:
            out[key.strip()] = yaml_load(text)
        except yaml.YAMLError:
            raise ConfigError(f"--set {pair!r}: the value is not valid YAML") from None
    return out


def set_dotted(raw: dict, overrides: dict) -> dict:
    """Apply dotted-key overrides to a nested dict (keys are checked by ``from_dict``)."""
    raw = deep_merge(raw, {})
    for key, value in overrides.items():
        parts = key.split(".")
        if len(parts) == 1:
            raw[key] = value
            continue
        if len(parts) != 2:
            raise ConfigError(f"override key {key!r} must look like 'section.field'")
        section, name = parts
        if section not in SECTIONS:
            raise ConfigError(f"unknown config key {key!r}; allowed sections: {list(SECTIONS)}")
        raw = _drop_shadowed(raw, {section: {name: value}})
        raw.setdefault(section, {})
        raw[section] = dict(raw[section], **{name: value})
    return raw


def load(path: str | None = None, overrides: dict | None = None) -> Config:
    """Load a YAML config (default: the paper preset's defaults) plus dotted overrides."""
    raw = _read_yaml(path) if path else {}
    return from_dict(set_dotted(raw, overrides or {}))


def dump(cfg: Config) -> str:
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)


# -------------------------------------------------------------------- comparison
REPORT_ONLY = tuple(f"report.{f.name}" for f in dataclasses.fields(ReportConfig))
# Fields a resume may change besides report.* and a larger train.episodes: they steer
# the host only and leave the numbers as they are.
RESUME_FREE = ("train.keep_checkpoints",)
RESUME_ALLOWED = "report.*, train.keep_checkpoints and a larger train.episodes"


def differences(old: Config, new: Config) -> list[tuple[str, Any, Any]]:
    """(dotted key, old value, new value) for every field that differs, in field order."""
    a, b = _flat(old), _flat(new)
    return [(k, a[k], b[k]) for k in a if a[k] != b[k]]


def _flat(cfg: Config) -> dict:
    out = {"preset": cfg.preset}
    for name in SECTIONS:
        for f in dataclasses.fields(SECTIONS[name]):
            out[f"{name}.{f.name}"] = getattr(getattr(cfg, name), f.name)
    return out


def resume_conflicts(old: Config, new: Config) -> list[str]:
    """What forbids continuing a run of ``old`` with config ``new``, one entry per field
    (``key: old -> new``). Allowed: report-only fields, ``RESUME_FREE`` and a larger
    train.episodes (it extends the run). Everything else would mix two configs in one run."""
    out = []
    for key, a, b in differences(old, new):
        if key in REPORT_ONLY or key in RESUME_FREE or (key == "train.episodes" and b > a):
            continue
        note = " (train.episodes may only grow)" if key == "train.episodes" else ""
        out.append(f"{key}: {_show(a)} -> {_show(b)}{note}")
    return out


def _show(v) -> str:
    return repr(list(v) if isinstance(v, tuple) else v)


def vmappable_fields() -> list[str]:
    """Dotted names of the fields that may differ between runs of one jitted call."""
    return [
        f"{name}.{f.name}"
        for name, cls in SECTIONS.items()
        for f in dataclasses.fields(cls)
        if f.metadata.get("vmap")
    ]


def static_part(cfg: Config) -> Config:
    """The config with every vmappable field reset to its default. Not validated: it
    is a key, not a config to run (a default need not pass a cross-check that the
    config's own value passes, e.g. apf.min_trajectories=auto with apf.good_fraction)."""
    return _unchecked(cfg, {k: _default(k) for k in vmappable_fields()})


def _unchecked(cfg: Config, overrides: dict, **sections) -> Config:
    """``cfg`` with dotted-key ``overrides`` and whole ``sections`` (or ``preset``)
    replaced, built without ``Config``'s validation."""
    values = {"preset": cfg.preset, **{name: getattr(cfg, name) for name in SECTIONS}, **sections}
    for dotted, value in overrides.items():
        name, field_name = dotted.split(".")
        values[name] = dataclasses.replace(values[name], **{field_name: value})
    out = object.__new__(Config)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out


# Fields that only steer the host loop or the report, not the compiled program.
_HOST_ONLY = ("train.apf", "train.seeds", "train.episodes", "train.chunk_episodes", "train.keep_checkpoints")


def program_key(cfg: Config) -> Config:
    """What the compiled training program depends on (its cache key); shapes such as
    the number of runs are keyed separately by jit itself. The sections of the
    algorithms not in use do not count."""
    idle = {name: SECTIONS[name]() for name in REGISTRY if name != cfg.agent.algorithm}
    resets = {k: _default(k) for k in (*vmappable_fields(), *_HOST_ONLY)}
    return _unchecked(cfg, resets, preset="", report=ReportConfig(), **idle)


def batch_key(cfg: Config) -> tuple:
    """Configs with equal batch keys can train as one batch of runs of one compiled
    program (a sweep's points): the same program, and the same agents, seeds and
    episodes in the same chunks. They may differ in vmappable fields, the report
    section, the preset and the sections of algorithms not in use."""
    t = cfg.train
    return program_key(cfg), t.apf, t.seeds, t.episodes, t.chunk_episodes


def _default(dotted: str):
    section, name = dotted.split(".")
    return next(f.default for f in dataclasses.fields(SECTIONS[section]) if f.name == name)


def read_run_config(run_dir: str) -> Config:
    """The config in ``run_dir/config.yaml`` (a pooled directory's ``pooled_from`` aside)."""
    raw = read_yaml_file(os.path.join(run_dir, "config.yaml"), "run config")
    if isinstance(raw, dict):
        raw = {k: v for k, v in raw.items() if k != "pooled_from"}
    return from_dict(raw)
