"""Which configs are one run, one program or one batch: the field-by-field
differences, what a resume may change, and the keys that the compiled-program cache
and a sweep's batching go by.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from apfjax.config.schema import FIXED, SECTIONS, Config, ReportConfig, default

REPORT_ONLY = tuple(f"report.{f.name}" for f in dataclasses.fields(ReportConfig))
# Fields a resume may change besides report.* and a larger train.episodes: they steer
# the host only and leave the numbers as they are.
RESUME_FREE = ("train.keep_checkpoints",)
RESUME_ALLOWED = "report.*, train.keep_checkpoints and a larger train.episodes"


def flat(cfg: Config) -> dict:
    """Dotted key -> value of every field of ``cfg``, in config.yaml's order."""
    out = {"preset": cfg.preset}
    for name, section in cfg.sections().items():
        for f in dataclasses.fields(section):
            out[f"{name}.{f.name}"] = getattr(section, f.name)
    return out


def differences(old: Config, new: Config) -> list[tuple[str, Any, Any]]:
    """(dotted key, old value, new value) for every field that differs, in field order
    (None for a field of an agent's own section that the other config has not)."""
    a, b = flat(old), flat(new)
    keys = list(a) + [k for k in b if k not in a]
    return [(k, a.get(k), b.get(k)) for k in keys if a.get(k) != b.get(k) or (k in a) != (k in b)]


def changes(old: Config, new: Config, ignore=()) -> list[str]:
    """``key: old -> new`` for every field that differs (``differences``), those in
    ``ignore`` aside: how a refusal names them."""
    return [f"{k}: {show(a)} -> {show(b)}" for k, a, b in differences(old, new) if k not in ignore]


def resume_conflicts(old: Config, new: Config) -> list[str]:
    """What forbids continuing a run of ``old`` with config ``new``, one entry per field
    (``key: old -> new``). Allowed: report-only fields, ``RESUME_FREE`` and a larger
    train.episodes (it extends the run). Everything else would mix two configs in one run."""
    out = []
    for key, a, b in differences(old, new):
        if key in REPORT_ONLY or key in RESUME_FREE or (key == "train.episodes" and b > a):
            continue
        note = " (train.episodes may only grow)" if key == "train.episodes" else ""
        out.append(f"{key}: {show(a)} -> {show(b)}{note}")
    return out


def show(v) -> str:
    """A field's value as a refusal shows it (a tuple as the list config.yaml holds)."""
    return repr(list(v) if isinstance(v, tuple) else v)


def vmappable_fields(cfg: Config | None = None) -> list[str]:
    """Dotted names of the fields that may differ between runs of one jitted call: of
    ``cfg``'s sections, or (None) of every section, each registered agent's included."""
    sections = SECTIONS if cfg is None else {name: type(s) for name, s in cfg.sections().items()}
    return [f"{name}.{f.name}" for name, cls in sections.items() for f in dataclasses.fields(cls)
            if f.metadata.get("vmap")]


def static_part(cfg: Config) -> Config:
    """The config with every vmappable field reset to its default. Not validated: it
    is a key, not a config to run (a default need not pass a cross-check that the
    config's own value passes, e.g. apf.min_trajectories=auto with apf.good_fraction)."""
    return _unchecked(cfg, {k: default(k) for k in vmappable_fields(cfg)})


def _unchecked(cfg: Config, overrides: dict, **sections) -> Config:
    """``cfg`` with dotted-key ``overrides`` and whole ``sections`` (or ``preset``)
    replaced, built without ``Config``'s validation."""
    values = {"preset": cfg.preset, "own": cfg.own, **{name: getattr(cfg, name) for name in FIXED}, **sections}
    for dotted, value in overrides.items():
        name, field_name = dotted.split(".")
        slot = name if name in FIXED else "own"
        values[slot] = dataclasses.replace(values[slot], **{field_name: value})
    out = object.__new__(Config)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out


# Fields that only steer the host loop or the report, not the compiled program.
_HOST_ONLY = ("train.apf", "train.seeds", "train.episodes", "train.chunk_episodes", "train.keep_checkpoints")


def program_key(cfg: Config) -> Config:
    """What the compiled training program depends on (its cache key); shapes such as
    the number of runs are keyed separately by jit itself."""
    resets = {k: default(k) for k in (*vmappable_fields(cfg), *_HOST_ONLY)}
    return _unchecked(cfg, resets, preset="", report=ReportConfig())


def batch_key(cfg: Config) -> tuple:
    """Configs with equal batch keys can train as one batch of runs of one compiled
    program (a sweep's points): the same program, and the same agents, seeds and
    episodes in the same chunks. They may differ in vmappable fields, the report
    section and the preset."""
    t = cfg.train
    return program_key(cfg), t.apf, t.seeds, t.episodes, t.chunk_episodes
