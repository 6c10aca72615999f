"""Fixed-size trajectory priority queue: the best ``capacity`` episodes by return.

Entries are kept sorted by return, highest first, in static-shape arrays inside the
jitted train state. An entry holds the episode's environment return, its potential
states (integer cell indices, from s0 to the last s') and how many of them are valid.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class Queue(NamedTuple):
    returns: jax.Array  # (K,) float32, descending; -inf in empty slots
    lengths: jax.Array  # (K,) int32, number of valid states per entry
    states: jax.Array  # (K, T, Z) int32 cell indices
    count: jax.Array  # () int32, filled slots


def init(capacity: int, max_states: int, state_dim: int) -> Queue:
    return Queue(
        returns=jnp.full((capacity,), -jnp.inf, jnp.float32),
        lengths=jnp.zeros((capacity,), jnp.int32),
        states=jnp.zeros((capacity, max_states, state_dim), jnp.int32),
        count=jnp.zeros((), jnp.int32),
    )


def insert(queue: Queue, ret: jax.Array, states: jax.Array, length: jax.Array, mask=True) -> Queue:
    """Insert one trajectory, keeping the order; when full, it replaces the lowest
    entry only if its return is strictly higher. Among equal returns the older entry
    stays first. ``states``: (T, Z); ``length``: valid states in it."""
    capacity = queue.returns.shape[0]
    full = queue.count >= capacity
    accept = jnp.logical_and(mask, jnp.logical_or(~full, ret > queue.returns[-1]))
    filled = jnp.arange(capacity) < queue.count
    pos = jnp.sum(filled & (queue.returns >= ret))
    idx = jnp.arange(capacity)
    src = jnp.where(idx <= pos, idx, idx - 1)  # shift the tail down by one
    at_pos = (idx == pos) & accept

    def place(old, new):
        shifted = jnp.where(accept, old[src], old)
        cond = at_pos.reshape((-1,) + (1,) * (old.ndim - 1))
        return jnp.where(cond, new, shifted)

    return Queue(
        returns=place(queue.returns, ret.astype(jnp.float32)),
        lengths=place(queue.lengths, length.astype(jnp.int32)),
        states=place(queue.states, states.astype(jnp.int32)),
        count=jnp.minimum(queue.count + accept.astype(jnp.int32), capacity),
    )


SPLITS = ("ties_good", "exact_relabel")


def _n_good(queue: Queue, good_fraction) -> jax.Array:
    """ceil(count · good_fraction), at least 1: how many top entries are good."""
    capacity = queue.returns.shape[0]
    return jnp.clip(jnp.ceil(queue.count * good_fraction).astype(jnp.int32), 1, capacity)


def split(queue: Queue, good_fraction, rule: str = "ties_good") -> tuple[jax.Array, jax.Array]:
    """Good / bad masks (K,) bool over the stored entries. The top ``good_fraction`` of
    them (rounded up) are good; with ``rule="ties_good"`` entries tied with the last
    good return are good too, with ``"exact_relabel"`` exactly that many are (ties
    below the cut stay bad here; ``sample`` relabels them once drawn)."""
    capacity = queue.returns.shape[0]
    filled = jnp.arange(capacity) < queue.count
    n_good = _n_good(queue, good_fraction)
    if rule == "ties_good":
        good = filled & (queue.returns >= queue.returns[n_good - 1])
    elif rule == "exact_relabel":
        good = filled & (jnp.arange(capacity) < n_good)
    else:
        raise ValueError(f"split={rule!r}; allowed values: {list(SPLITS)}")
    return good, filled & ~good


def sample(queue: Queue, rng: jax.Array, n_good: int, n_bad: int, good_fraction, rule: str = "ties_good"):
    """Draw ``n_good`` good and ``n_bad`` bad entries without replacement (``split``'s
    groups under ``rule``).

    Returns (idx (n,), valid (n,) bool, is_good (n,) bool) with n = n_good + n_bad.
    If a group has fewer members than asked, the extra draws are marked invalid.
    With ``rule="exact_relabel"`` a drawn bad entry whose return equals the last good
    entry's is labelled good (``is_good`` true), as the authors' code does.
    """
    good, bad = split(queue, good_fraction, rule)
    key_good, key_bad = jax.random.split(rng)

    def draw(key, members, k):
        score = jnp.where(members, jax.random.uniform(key, members.shape), -1.0)
        _, idx = jax.lax.top_k(score, k)
        return idx, members[idx]

    idx_g, ok_g = draw(key_good, good, n_good)
    idx_b, ok_b = draw(key_bad, bad, n_bad)
    idx = jnp.concatenate([idx_g, idx_b])
    valid = jnp.concatenate([ok_g, ok_b])
    relabel = jnp.zeros(n_bad, bool)
    if rule == "exact_relabel":
        threshold = queue.returns[_n_good(queue, good_fraction) - 1]
        relabel = ok_b & (queue.returns[idx_b] == threshold)
    is_good = jnp.concatenate([jnp.ones(n_good, bool), relabel])
    return idx, valid, is_good


def has_signal(queue: Queue, min_trajectories: int) -> jax.Array:
    """True once the queue holds ``min_trajectories`` and its best return beats its worst."""
    worst = queue.returns[jnp.maximum(queue.count - 1, 0)]
    return (queue.count >= min_trajectories) & (queue.returns[0] > worst)
