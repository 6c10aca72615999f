"""Configs from files and the command line: YAML (with ``1e-3`` read as a number),
``extends:`` chains, ``--set key=value`` overrides, and config.yaml's text.
"""

from __future__ import annotations

import os
import re

import yaml

from apfjax.config.schema import Config, ConfigError, deep_merge, drop_shadowed, from_dict, set_dotted, to_dict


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


def read_mapping(path: str, seen: tuple = ()) -> dict:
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
    base = read_mapping(beside, seen + (path,))
    return deep_merge(drop_shadowed(base, raw), raw)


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


def load(path: str | None = None, overrides: dict | None = None) -> Config:
    """Load a YAML config (default: the paper preset's defaults) plus dotted overrides."""
    raw = read_mapping(path) if path else {}
    return from_dict(set_dotted(raw, overrides or {}))


def dump(cfg: Config) -> str:
    """config.yaml's text for ``cfg``."""
    return yaml.safe_dump(to_dict(cfg), sort_keys=False)

