"""Per-run hyperparameters: the config's vmappable fields as one pytree of arrays.

Runs of one jitted call share the static config but each carries its own
``HyperParams``, so a sweep over learning rates, γ_F or noise is one ``vmap``.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import jax.numpy as jnp
import numpy as np

from apfjax.config import Config


class HyperParams(NamedTuple):
    actor_lr: jnp.ndarray
    critic_lr: jnp.ndarray
    gamma: jnp.ndarray
    tau: jnp.ndarray
    epsilon: jnp.ndarray
    noise_sigma: jnp.ndarray
    apf_lr: jnp.ndarray
    gamma_f: jnp.ndarray
    warmup_updates: jnp.ndarray
    good_fraction: jnp.ndarray


def from_config(cfg: Config) -> dict:
    """The vmappable numbers of one config, as Python floats/ints."""
    a, p = cfg.agent, cfg.apf
    return dict(
        actor_lr=a.actor_lr, critic_lr=a.critic_lr, gamma=a.gamma, tau=a.tau,
        epsilon=a.epsilon, noise_sigma=a.noise_sigma, apf_lr=p.lr, gamma_f=p.gamma_f,
        warmup_updates=p.warmup_updates, good_fraction=p.good_fraction,
    )


def stack(configs: Sequence[Config]) -> HyperParams:
    """One HyperParams with a leading run axis (len(configs),)."""
    rows = [from_config(c) for c in configs]
    cols = {k: np.asarray([r[k] for r in rows]) for k in HyperParams._fields}
    return HyperParams(**{
        k: jnp.asarray(v, jnp.int32 if k == "warmup_updates" else jnp.float32) for k, v in cols.items()
    })
