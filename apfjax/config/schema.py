"""The config's schema: its sections, each field with its checks and its meaning,
``Config``, the whole experiment config, checked on construction, and its mapping
form (``to_dict``, ``from_dict``, ``set_dotted``), as config.yaml holds it.

A config has its ``preset`` name and these sections: ``env``, ``agent`` (the fields
the algorithms share), the own section of the agent in use (``Config.own``: the
``CONFIG`` dataclass of the module that ``agent.algorithm`` names in
``apfjax.agents.REGISTRY``, written under that name, e.g. ``td3:``), ``apf``, ``train``
and ``report``. Every field's meaning is its ``doc`` (``config --list`` shows it).
An unknown key or a bad value raises ``ConfigError`` naming the key and what is
allowed.

The registry is read whenever a config is built, never at import, so an agent
registered at any time before a config is loaded is one of the choices, and
importing this module loads no JAX.

Fields marked ``vmap=True`` are numbers that may differ between runs of one jitted
call (learning rates, γ_F, noise...). The others are static: they fix shapes or the
program's structure, so runs that differ in them need separate compiles.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from apfjax.errors import UserError
from apfjax.fields import field_problem, number_type, setting
from envs import options


class ConfigError(UserError):
    """A config key or value is not allowed."""


# -------------------------------------------------------------------- the registry
def registry() -> dict:
    """``apfjax.agents.REGISTRY`` (agent.algorithm -> its module), as it is now."""
    from apfjax.agents import REGISTRY

    return REGISTRY


def own_section(algorithm: str) -> type:
    """The dataclass of ``algorithm``'s own section (its module's ``CONFIG``);
    ``ConfigError`` when no agent of that name is registered."""
    agents = registry()
    if algorithm not in agents:
        raise ConfigError(f"agent.algorithm={algorithm!r} is not allowed; allowed values: {list(agents)}")
    return agents[algorithm].CONFIG


def check_own(section, name: str) -> None:
    """Check an agent's own section (registered as ``name``): its fields, then the
    module's optional ``check(section, name)``."""
    _validate_section(name, section)
    module = registry()[name]
    problem = module.check(section, name) if hasattr(module, "check") else None
    if problem:
        raise ConfigError(problem)


# -------------------------------------------------------------------- the sections
# The env owns its options (``envs/options.py``): the ``env:`` section is that dataclass.
EnvConfig = options.EnvOptions


@dataclass(frozen=True)
class AgentConfig:
    """The fields the algorithms share; each one's own fields are in its section."""

    algorithm: str = setting("ddpg", doc="off-policy learner, a name in apfjax.agents.REGISTRY; its own fields "
                                         "are in the section of that name")
    actor_hidden: tuple = setting((512, 512), doc="actor MLP hidden widths")
    critic_hidden: tuple = setting((512, 512), doc="critic MLP hidden widths")
    actor_lr: float = setting(0.01, vmap=True, low=0.0, low_open=True, doc="actor Adam learning rate")
    critic_lr: float = setting(0.02, vmap=True, low=0.0, low_open=True, doc="critic Adam learning rate")
    gamma: float = setting(0.99, vmap=True, low=0.0, high=1.0, doc="discount factor")
    tau: float = setting(0.005, vmap=True, low=0.0, high=1.0, doc="Polyak rate of the target networks")
    batch_size: int = setting(64, low=1, doc="replay minibatch size")
    buffer_size: int = setting(10_000, low=1, doc="replay buffer capacity, transitions")
    exploration: str = setting("epsilon_greedy", choices=("epsilon_greedy", "gaussian"),
                          doc="exploration rule while training deterministic policies (ddpg, td3); sac "
                              "samples its own policy")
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
    potential_state: str = setting("tip", choices=("tip", "tip_goal"),
                                   doc="input of the potential: tip position, or tip and goal")
    cell: float = setting(0.1, low=0.0, low_open=True, doc="potential-state grid, m")
    hidden: tuple = setting((512, 256), doc="potential MLP hidden widths")
    lr: float = setting(0.02, vmap=True, low=0.0, low_open=True, doc="potential Adam learning rate")
    gamma_f: float = setting(1.0, vmap=True, low=0.0, high=1.0,
                             doc="discount of the shaping term F = gamma_f * phi(s') - phi(s)")
    warmup_updates: int = setting(1, vmap=True, low=0,
                             doc="APF updates before shaping starts (with at_least, 1 = once Φ has had one update; "
                                 "0 shapes with the untrained Φ from the first episode)")
    warmup_rule: str = setting("at_least", choices=("at_least", "more_than"),
                          doc="shaping is on once APF updates >= warmup_updates (at_least) or "
                              "> warmup_updates (more_than, the authors' code)")
    queue_capacity: int = setting(2000, low=2, doc="trajectories kept for potential updates")
    good_fraction: float = setting(0.5, vmap=True, low=0.0, high=1.0, low_open=True,
                                   doc="top fraction of the queue (by return) counted as good trajectories")
    good_batch: int = setting(32, low=1, doc="good trajectories per potential update")
    bad_batch: int = setting(32, low=1, doc="bad trajectories per potential update")
    min_trajectories: int | str = setting(64, low=1, words=("auto",),
                                     doc="queue entries before APF updates start: a number, or auto = "
                                         "good_batch / good_fraction, per run (the authors' code: 64 at 32 / 0.5)")
    shaping: str = setting("collection", choices=("collection", "update"),
                           doc="collection: shape rewards when stored; update: re-shape each sampled batch")
    split: str = setting("top_fraction", choices=("top_fraction", "ties_good", "exact_relabel"),
                    doc="good / bad, n = queue count x good_fraction: exactly the top floor(n) are good "
                        "(top_fraction, the paper's text); the top ceil(n) and every entry tied with the last of "
                        "them (ties_good); or exactly the top floor(n), a drawn bad entry tied with the last good "
                        "return relabelled good, and no update while the best return equals that of the last bad "
                        "entry of the authors' heap array (exact_relabel, the authors' code). At least 1 is good")
    adam: str = setting("optax", choices=("optax", "keras"), doc="Φ's Adam form, as agent.adam")

    @property
    def state_dim(self) -> int:
        """Entries of a potential state: the tip's xyz, or the tip's and the goal's."""
        return 3 if self.potential_state == "tip" else 6


@dataclass(frozen=True)
class TrainConfig:
    apf: tuple = setting((False, True), doc="APF off / on, one agent each, in run order: [false, true] trains "
                                       "<algorithm> and apf_<algorithm>")
    seeds: int = setting(20, low=1, doc="seeds per agent")
    seed: int = setting(0, vmap=True, low=0, doc="first seed id: seed i has id seed+i and key fold_in(PRNGKey(0), id)")
    episodes: int = setting(2000, low=1, doc="episodes per run")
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
    smooth_window: int = setting(100, low=1, doc="moving-average window of the learning curves, episodes")
    last_window: int = setting(100, low=1, doc="final episodes averaged per seed for the comparison")
    failure_threshold: float = setting(-20.0, doc="a seed fails if its last-window mean return is below this")
    ttest_on: str = setting("raw", choices=("raw", "smoothed"),
                            doc="what the paper's t-test (a comparison with the paper, not a test of the "
                                "study) compares: the seed-averaged per-episode env return, raw or "
                                "smoothed (each seed's trailing mean over report.smooth_window episodes), "
                                "each episode taken as one sample")
    bootstrap_samples: int = setting(2000, low=1, doc="bootstrap resamples for confidence intervals")
    ci: float = setting(0.95, low=0.0, high=1.0, low_open=True, doc="confidence level of the intervals")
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


# The sections every config has, by name; the agent's own section comes after ``agent``.
FIXED = {"env": EnvConfig, "agent": AgentConfig, "apf": APFConfig, "train": TrainConfig, "report": ReportConfig}


class _Sections(Mapping):
    """Section name -> its dataclass: ``env``, ``agent``, each registered agent's own
    section under its name, ``apf``, ``train`` and ``report``; read from the registry
    at every use, so that an agent registered later is there."""

    def _names(self) -> dict:
        own = {name: module.CONFIG for name, module in registry().items()}
        return {"env": EnvConfig, "agent": AgentConfig, **own, "apf": APFConfig, "train": TrainConfig,
                "report": ReportConfig}

    def __getitem__(self, name: str) -> type:
        return FIXED[name] if name in FIXED else self._names()[name]

    def __iter__(self):
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())


SECTIONS = _Sections()


def run_name(algorithm: str, apf_on: bool) -> str:
    """A run's agent name: ``td3`` without APF, ``apf_td3`` with it."""
    return f"apf_{algorithm}" if apf_on else algorithm


# -------------------------------------------------------------------- the config
@dataclass(frozen=True)
class Config:
    """The whole experiment config: ``preset`` and one frozen dataclass per section.
    ``own``: the section of the agent in use, an instance of the ``CONFIG`` of the
    module that ``agent.algorithm`` names (None: that dataclass's defaults)."""

    preset: str = "paper"
    env: EnvConfig = field(default_factory=EnvConfig)
    agent: AgentConfig = field(default_factory=AgentConfig)
    own: Any = None
    apf: APFConfig = field(default_factory=APFConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    report: ReportConfig = field(default_factory=ReportConfig)

    def __post_init__(self):
        for name, cls in FIXED.items():
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"section {name!r} must be a {cls.__name__}")
        _validate_section("env", self.env)
        _validate_section("agent", self.agent)
        cls = own_section(self.agent.algorithm)
        if self.own is None:
            object.__setattr__(self, "own", cls())
        elif type(self.own) is not cls:
            raise ConfigError(f"section {self.agent.algorithm!r} must be a {cls.__name__}")
        check_own(self.own, self.agent.algorithm)
        for name in ("apf", "train", "report"):
            _validate_section(name, getattr(self, name))
        _validate_cross(self)

    def sections(self) -> dict:
        """Section name -> section, in config.yaml's order; the agent's own section
        under its name."""
        return {"env": self.env, "agent": self.agent, self.agent.algorithm: self.own, "apf": self.apf,
                "train": self.train, "report": self.report}

    def replace(self, **overrides: Any) -> "Config":
        """A copy with dotted-key overrides, e.g. ``replace(**{"agent.actor_lr": 1e-3})``."""
        return from_dict(set_dotted(to_dict(self), overrides))

    @property
    def apf_state_dim(self) -> int:
        """Entries of APF's potential states (``APFConfig.state_dim``)."""
        return self.apf.state_dim

    @property
    def agents(self) -> tuple:
        """The experiment's agent (run) names in config order, e.g. ("td3", "apf_td3")."""
        return tuple(run_name(self.agent.algorithm, on) for on in self.train.apf)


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


def default(dotted: str):
    """The default of a field, e.g. ``default("agent.actor_lr")`` (an agent's own field
    under the agent's name)."""
    section, name = dotted.split(".")
    return next(f.default for f in dataclasses.fields(SECTIONS[section]) if f.name == name)


# -------------------------------------------------------------------- the mapping form
def to_dict(cfg: Config) -> dict:
    """Plain nested dict (lists for tuples), as written to ``config.yaml``: the agent's
    own section under its name, no other agent's."""
    out: dict[str, Any] = {"preset": cfg.preset}
    for name, section in cfg.sections().items():
        out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(section).items()}
    return out


def from_dict(raw: dict) -> Config:
    """Build a Config from a nested dict; unknown keys raise ``ConfigError``. A section
    of a registered agent other than ``agent.algorithm`` (config files written with
    every agent's section) is checked, then left out."""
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
    sections = {name: _section(name, raw.get(name)) for name in FIXED}
    for name in ("env", "agent"):  # agent.algorithm must be a name before it picks a section
        _validate_section(name, sections[name])
    algorithm = sections["agent"].algorithm
    own_section(algorithm)  # or one line naming the registered agents
    for name in registry():
        if name in raw and name != algorithm:
            check_own(_section(name, raw[name]), name)
    return Config(preset=preset, own=_section(algorithm, raw.get(algorithm)), **sections)


def _section(name: str, values):
    """Section ``name`` (a key of ``SECTIONS``) from its mapping (None: the defaults),
    with YAML's forms of a value turned into the field's type; not yet checked."""
    cls = SECTIONS[name]
    values = values or {}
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
    return cls(**kwargs)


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
    algorithm = agent.get("algorithm", default("agent.algorithm")) if isinstance(agent, dict) else default("agent.algorithm")
    allowed = [run_name(algorithm, False), run_name(algorithm, True)]
    if not isinstance(names, (list, tuple)) or not names or any(n not in allowed for n in names) or len(set(names)) != len(names):
        raise ConfigError(f"train.agents={names!r}: each entry must be one of {allowed} (agent.algorithm={algorithm!r}), "
                          "no repeats; or set train.apf, e.g. [false, true]")
    flags = [n == allowed[1] for n in names]
    if "apf" in train and list(train["apf"] or []) != flags:
        raise ConfigError(f"train.agents={list(names)!r} and train.apf={train['apf']!r} disagree; set only one of them")
    train["apf"] = flags
    return {**raw, "train": train}


# ``train.agents`` (run names) and ``train.apf`` (APF flags) say the same thing: a
# layer (a file over the one it extends, or an override) that sets one of them
# replaces the other one from below.
_SAME_MEANING = {"agents": "apf", "apf": "agents"}


def drop_shadowed(base: dict, top: dict) -> dict:
    """``base`` without the ``train`` key that ``top`` states in other words."""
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
        raw = drop_shadowed(raw, {section: {name: value}})
        raw.setdefault(section, {})
        raw[section] = dict(raw[section], **{name: value})
    return raw


def checked_section(name: str, values):
    """One of the sections every config has (``report``, say) from its mapping (None:
    the defaults), each field checked; the rules between sections need a whole
    config. Reads no registry."""
    section = _section(name, values)
    _validate_section(name, section)
    return section
