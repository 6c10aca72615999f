"""Per-run hyperparameters: the config's vmappable fields as one pytree of arrays.

Runs of one jitted call share the static config but each carries its own
``HyperParams``, so a sweep over learning rates, γ_F or noise is one ``vmap``. The
pytree is built from the fields' metadata (``vmap=True``): one namedtuple per
section the program reads: ``agent`` (the shared fields), ``own`` (the section of the
algorithm in use, ``cfg.own``, if it has such fields) and ``apf``, so
``hp.agent.actor_lr``, ``hp.own.target_noise`` (TD3's), ``hp.apf.lr``. An agent reads
its numbers under ``own`` whatever name it is registered under.
Leaves are float32, or int32 for int fields; () per run, (R,) when stacked.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from apfjax.config import Config
from apfjax.fields import type_name


def vmapped(section) -> tuple:
    """The vmappable fields of a config section (its dataclass or an instance), in
    declaration order."""
    return tuple(f for f in dataclasses.fields(section) if f.metadata.get("vmap"))


def sections(cfg: Config) -> tuple:
    """(pytree name, config section's name) of the sections whose numbers the compiled
    program reads, in pytree order: ("agent", "agent"), ("own", <algorithm>), ("apf",
    "apf"). A pytree name is also the ``Config`` attribute that holds the section."""
    parts = (("agent", "agent"), ("own", cfg.agent.algorithm), ("apf", "apf"))
    return tuple((name, section) for name, section in parts if vmapped(getattr(cfg, name)))


@functools.lru_cache(maxsize=None)
def _section_type(section: str, cls: type):
    return collections.namedtuple(f"{section}_hp", [f.name for f in vmapped(cls)])


@functools.lru_cache(maxsize=None)
def _type(names: tuple):
    return collections.namedtuple("HyperParams", names)  # one type per set of sections


def stack(configs: Sequence[Config]):
    """One HyperParams with a leading run axis (len(configs),). The configs must
    share ``agent.algorithm`` (they run in one program)."""
    algorithm = configs[0].agent.algorithm
    if any(c.agent.algorithm != algorithm for c in configs):
        raise ValueError("configs stacked into one HyperParams must share agent.algorithm")
    parts = sections(configs[0])
    out = {}
    for name, section in parts:
        cls = type(getattr(configs[0], name))
        cols = {}
        for f in vmapped(cls):
            dtype = jnp.int32 if type_name(f) == "int" else jnp.float32
            cols[f.name] = jnp.asarray(np.asarray([getattr(getattr(c, name), f.name) for c in configs]), dtype)
        out[name] = _section_type(section, cls)(**cols)
    return _type(tuple(name for name, _ in parts))(**out)


def of(cfg: Config):
    """One run's HyperParams (no run axis), e.g. for a lone agent's update or act."""
    return jax.tree.map(lambda x: x[0], stack([cfg]))
