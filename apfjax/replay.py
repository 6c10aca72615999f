"""FIFO replay buffer as pure functions on a pytree (one run; vmap for many).

The buffer keeps the ``capacity`` most recent transitions. ``add`` takes a ``mask`` so
that steps the agent did not take (its episode already ended) leave it untouched.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Transition(NamedTuple):
    """One transition; a batch has a leading axis on every field.

    obs, next_obs: (O,); action: (A,); env_reward, reward: () where ``reward`` is
    what the agent learns from (shaped at collection time when APF is on);
    terminal: () 1.0 if the episode ended without bootstrapping.
    """

    obs: jax.Array
    action: jax.Array
    env_reward: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminal: jax.Array


class Replay(NamedTuple):
    data: Transition  # every field has a leading (capacity,) axis
    ptr: jax.Array  # () int32, next slot to write
    size: jax.Array  # () int32, filled slots


def init(capacity: int, obs_size: int, action_size: int) -> Replay:
    z = lambda *shape: jnp.zeros((capacity, *shape), jnp.float32)  # noqa: E731
    data = Transition(z(obs_size), z(action_size), z(), z(), z(obs_size), z())
    return Replay(data, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity(buffer: Replay) -> int:
    return buffer.data.obs.shape[0]


def add(buffer: Replay, item: Transition, mask: jax.Array) -> Replay:
    """Write ``item`` over the oldest slot when ``mask`` is true; else change nothing."""
    ptr = buffer.ptr
    data = jax.tree.map(lambda store, x: store.at[ptr].set(jnp.where(mask, x, store[ptr])), buffer.data, item)
    step = mask.astype(jnp.int32)
    return Replay(data, (ptr + step) % capacity(buffer), jnp.minimum(buffer.size + step, capacity(buffer)))


def sample(buffer: Replay, rng: jax.Array, batch_size: int) -> Transition:
    """Uniform batch (with replacement) from the filled part. With an empty buffer the
    batch is slot 0 (zeros): callers gate learning on ``size >= batch_size``."""
    idx = jax.random.randint(rng, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    return jax.tree.map(lambda store: store[idx], buffer.data)
