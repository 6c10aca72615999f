"""The run axis of one jitted call: points × agents × seeds, flattened in that order.

A *point* is one config (a sweep has several with one ``config.batch_key``). The
agents are the algorithm without and/or with APF (``train.apf``), named like
``td3`` and ``apf_td3``. Each run gets its hyperparameters from its point, APF on
or off from its agent, and its key from its *seed id* only: seed index i of a point
has id ``train.seed + i``, so a run with ``train.seed=s, seeds=n`` holds seeds
s..s+n-1, the same seeds as any other run whose range covers them (runs of disjoint
ranges pool into one with more seeds). Both agents of a seed share the key (common
random numbers: same initial networks, same goals).
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from apfjax.training import hparams
from apfjax.config import Config, ConfigError, batch_key


class Layout(NamedTuple):
    points: tuple  # (P,) Config
    agents: tuple  # (A,) names, e.g. ("td3", "apf_td3")
    seeds: int  # S
    apf: tuple  # (A,) bool, APF on per agent

    @property
    def n_runs(self) -> int:
        return len(self.points) * len(self.agents) * self.seeds

    def index(self, run: int) -> tuple[int, str, int]:
        """Run index -> (point, agent name, seed index)."""
        per_point = len(self.agents) * self.seeds
        p, rest = divmod(run, per_point)
        a, s = divmod(rest, self.seeds)
        return p, self.agents[a], s

    def seed_id(self, run: int) -> int:
        """The seed id of run ``run``: its point's train.seed + its seed index."""
        p, _, s = self.index(run)
        return self.points[p].train.seed + s

    def split(self, array: np.ndarray) -> list[np.ndarray]:
        """(R, ...) -> one (A, S, ...) array per point."""
        shaped = array.reshape((len(self.points), len(self.agents), self.seeds) + array.shape[1:])
        return [shaped[p] for p in range(len(self.points))]


def make_layout(points: Sequence[Config]) -> Layout:
    points = tuple(points)
    if not points:
        raise ConfigError("an experiment needs at least one config")
    key = batch_key(points[0])
    for cfg in points[1:]:
        if batch_key(cfg) != key:
            raise ConfigError("configs batched in one call must differ only in vmappable fields, the report "
                              "section or the preset (see config.batch_key)")
    first = points[0]
    return Layout(points, first.agents, first.train.seeds, tuple(first.train.apf))


def run_inputs(layout: Layout, base_key: jax.Array | None = None):
    """(keys (R, 2) uint32, HyperParams (R,), apf_on (R,) bool) for ``Train.init``.

    A run's key is fold_in(base, seed id), seed id = point's train.seed + seed index,
    with base = PRNGKey(0) unless ``base_key`` is given (it may be traced)."""
    keys, configs, apf_on = [], [], []
    for run in range(layout.n_runs):
        p, agent, seed = layout.index(run)
        cfg = layout.points[p]
        base = jax.random.PRNGKey(0) if base_key is None else base_key
        keys.append(jax.random.fold_in(base, cfg.train.seed + seed))
        configs.append(cfg)
        apf_on.append(layout.apf[layout.agents.index(agent)])
    return jnp.stack(keys), hparams.stack(configs), jnp.asarray(apf_on)
