"""Per-run hyperparameters: the config's vmappable fields as one pytree of arrays.

Runs of one jitted call share the static config but each carries its own
``HyperParams``, so a sweep over learning rates, γ_F or noise is one ``vmap``. The
pytree is built from the fields' metadata (``vmap=True``): one namedtuple per
section the program reads (``agent``, the algorithm's own section if it has such
fields, ``apf``), so ``hp.agent.actor_lr``, ``hp.td3.target_noise``, ``hp.apf.lr``.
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

from apfjax.config import SECTIONS, Config
from apfjax.fields import type_name


def vmapped(section: str) -> tuple:
    """The vmappable fields of a section, in declaration order."""
    return tuple(f for f in dataclasses.fields(SECTIONS[section]) if f.metadata.get("vmap"))


def sections(cfg: Config) -> tuple:
    """The sections whose numbers the compiled program reads, in pytree order."""
    return tuple(s for s in ("agent", cfg.agent.algorithm, "apf") if vmapped(s))


@functools.lru_cache(maxsize=None)
def _section_type(section: str):
    return collections.namedtuple(f"{section}_hp", [f.name for f in vmapped(section)])


@functools.lru_cache(maxsize=None)
def _type(names: tuple):
    return collections.namedtuple("HyperParams", names)  # one type per set of sections


def stack(configs: Sequence[Config]):
    """One HyperParams with a leading run axis (len(configs),). The configs must
    share ``agent.algorithm`` (they run in one program)."""
    names = sections(configs[0])
    if any(sections(c) != names for c in configs):
        raise ValueError("configs stacked into one HyperParams must share agent.algorithm")
    out = {}
    for section in names:
        cols = {}
        for f in vmapped(section):
            dtype = jnp.int32 if type_name(f) == "int" else jnp.float32
            cols[f.name] = jnp.asarray(np.asarray([getattr(getattr(c, section), f.name) for c in configs]), dtype)
        out[section] = _section_type(section)(**cols)
    return _type(names)(**out)


def of(cfg: Config):
    """One run's HyperParams (no run axis), e.g. for a lone agent's update or act."""
    return jax.tree.map(lambda x: x[0], stack([cfg]))
