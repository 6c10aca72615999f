"""FIFO replay buffer as pure functions on a pytree (one run; vmap for many).

The buffer keeps the ``capacity`` most recent transitions. ``add`` takes a ``mask`` so
that steps the agent did not take (its episode already ended) leave it untouched.
Transitions are stored packed, one float32 row each, so a write is one scatter and a
batch one gather (per-field arrays would cost six of each per step on a GPU).
"""

from __future__ import annotations

from typing import NamedTuple

import chex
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
    rows: jax.Array  # (capacity, 2 O + A + 3) packed transitions
    ptr: jax.Array  # () int32, next slot to write
    size: jax.Array  # () int32, filled slots


def row_width(obs_size: int, action_size: int) -> int:
    return 2 * obs_size + action_size + 3


def init(capacity: int, obs_size: int, action_size: int) -> Replay:
    rows = jnp.zeros((capacity, row_width(obs_size, action_size)), jnp.float32)
    return Replay(rows, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def pack(t: Transition) -> jax.Array:
    """Transition (leading axes ...) -> rows (..., 2 O + A + 3)."""
    scalar = lambda x: jnp.asarray(x, jnp.float32)[..., None]  # noqa: E731
    return jnp.concatenate(
        [t.obs, t.action, scalar(t.env_reward), scalar(t.reward), t.next_obs, scalar(t.terminal)], axis=-1
    ).astype(jnp.float32)


def unpack(rows: jax.Array, obs_size: int) -> Transition:
    """rows (..., 2 O + A + 3) -> Transition."""
    action_size = rows.shape[-1] - 2 * obs_size - 3
    cuts = [obs_size, obs_size + action_size]
    cuts += [cuts[-1] + 1, cuts[-1] + 2, cuts[-1] + 2 + obs_size]
    obs, action, env_reward, reward, next_obs, terminal = jnp.split(rows, cuts, axis=-1)
    return Transition(obs, action, env_reward[..., 0], reward[..., 0], next_obs, terminal[..., 0])


def capacity(buffer: Replay) -> int:
    return buffer.rows.shape[0]


def add(buffer: Replay, item: Transition, mask: jax.Array) -> Replay:
    """Write ``item`` over the oldest slot when ``mask`` is true; else change nothing."""
    ptr = buffer.ptr
    row = pack(item)
    chex.assert_shape(row, buffer.rows.shape[1:])
    # a masked write goes to the row past the end, which the scatter drops: one
    # scatter, no read of the slot it would overwrite
    slot = jnp.where(mask, ptr, capacity(buffer))
    rows = buffer.rows.at[slot].set(row, mode="drop", unique_indices=True)
    step = jnp.asarray(mask).astype(jnp.int32)
    return Replay(rows, (ptr + step) % capacity(buffer), jnp.minimum(buffer.size + step, capacity(buffer)))


SAMPLINGS = ("with_replacement", "without_replacement")


def subset_indices(rng: jax.Array, n: jax.Array, k: int) -> jax.Array:
    """k distinct indices, a uniform random k-subset of [0, n) (n >= k), by Floyd's
    algorithm: for i = 0 … k−1 with j_i = n−k+i draw t_i ~ U{0, …, j_i}; take t_i,
    or j_i if t_i is taken already. Returns (k,) int32; the order within the subset
    is not random (a batch's losses are means over it). Work O(k²) and k random
    draws, whatever n (a permutation or a top-k over n random keys costs O(n) per
    batch)."""
    t = jax.random.randint(rng, (k,), 0, n - k + jnp.arange(k, dtype=jnp.int32) + 1)
    return floyd_picks(t, n)


def floyd_picks(t: jax.Array, n: jax.Array) -> jax.Array:
    """Floyd's picks (k,) int32 for the draws t (k,) int32, t_i in [0, n−k+i].

    Floyd's loop is sequential; this computes the same picks with vector steps only
    (no loop nested in the environment-step loop). t_i is taken iff it equals an
    earlier t_l, or it is j_m for some m < i and step m took j_m. That last clause
    follows a chain of strictly earlier steps i → m → …, resolved by pointer jumping
    in ceil(log2 k) steps: a step's pointer (to itself at a chain's end) and its taken
    bit are packed in one int32, so each jump is one (k,) gather (on a CPU such small
    ops cost per operation, not per element)."""
    k = t.shape[0]
    base = n - k
    i = jnp.arange(k, dtype=jnp.int32)
    first = jnp.min(jnp.where(t[:, None] == t[None, :], i[:, None], k), axis=0)  # first l with t_l == t_i
    m = t - base  # t_i == j_m
    ptr = jnp.where((m >= 0) & (m < i), m, i)
    code = ptr * 2 + (first < i).astype(jnp.int32)  # (pointer, taken bit)
    for _ in range(max(k - 1, 1).bit_length()):  # chains are shorter than k
        hop = code.at[code >> 1].get(mode="promise_in_bounds")  # the pointed-at step's (pointer, bit)
        code = (hop & ~1) | ((code | hop) & 1)
    return jnp.where((code & 1) == 1, base + i, t)


def sample(buffer: Replay, rng: jax.Array, batch_size: int, obs_size: int,
           sampling: str = "with_replacement") -> Transition:
    """Uniform batch from the filled part: ``batch_size`` independent draws
    (``sampling="with_replacement"``) or a uniform subset with no repeats
    (``"without_replacement"``, ``subset_indices``). While the buffer holds fewer
    than ``batch_size`` transitions the batch includes unfilled (zero) slots:
    callers gate learning on ``size >= batch_size``."""
    if sampling == "with_replacement":
        idx = jax.random.randint(rng, (batch_size,), 0, jnp.maximum(buffer.size, 1))
    elif sampling == "without_replacement":
        idx = subset_indices(rng, jnp.maximum(buffer.size, batch_size), batch_size)
    else:
        raise ValueError(f"replay_sampling={sampling!r}; allowed values: {list(SAMPLINGS)}")
    return unpack(buffer.rows[idx], obs_size)


def stored(buffer: Replay, obs_size: int) -> Transition:
    """All slots as a Transition (filled ones are the first ``size``), for inspection."""
    return unpack(buffer.rows, obs_size)
