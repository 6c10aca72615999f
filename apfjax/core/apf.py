"""Adaptive potential function (APF): potential states, targets, update and shaping.

Φ is an MLP over coarse *potential states* Z(s) = floor(x / cell) (integer cells;
fed to Φ as cell · index, in metres). After each episode it regresses, for every
distinct cell in 32 good and 32 bad sampled trajectories, the target
(N_g − N_b) / (N_g + N_b). Shapes are static: each occurrence of a cell is weighted
by 1 / (N_g + N_b), so the loss equals the mean over distinct cells.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp
import optax

from apfjax.core import trajectory_queue as tq
from apfjax.core.pytrees import select
from apfjax.core.networks import Potential
from apfjax.core.optim import init_with_lr, make_optimizer

_SENTINEL = jnp.iinfo(jnp.int32).max


class APFState(NamedTuple):
    params: dict
    opt_state: optax.OptState
    updates: jax.Array  # () int32, APF updates done so far


def potential_state(obs: jax.Array, dim: int, cell: float) -> jax.Array:
    """Z(s): obs (..., O) -> integer cells (..., dim) of the first ``dim`` entries
    (tip xyz, or tip xyz + goal xyz)."""
    return jnp.floor(obs[..., :dim] / cell).astype(jnp.int32)


def init(rng: jax.Array, net: Potential, dim: int, lr: jax.Array, adam: str = "optax") -> APFState:
    """Φ's parameters and its Adam (``adam``: see ``optim.make_optimizer``) at rate ``lr``."""
    params = net.init(rng, jnp.zeros((dim,), jnp.float32))
    opt = init_with_lr(make_optimizer(adam), params, lr)
    return APFState(params, opt, jnp.zeros((), jnp.int32))


def potential(net: Potential, params, z: jax.Array, cell: float) -> jax.Array:
    """Φ(z) for integer cells z (..., dim) -> (...,)."""
    return net.apply(params, z.astype(jnp.float32) * cell)


def shaping(net, params, z, z_next, gamma_f, cell: float) -> jax.Array:
    """F(s, s') = γ_F · Φ(Z(s')) − Φ(Z(s)); z, z_next: (..., dim) -> (...,)."""
    phi = potential(net, params, jnp.stack([z, z_next]), cell)  # one pass for both
    return gamma_f * phi[1] - phi[0]


WARMUP_RULES = ("at_least", "more_than")


def warmed_up(updates: jax.Array, warmup_updates: jax.Array, rule: str = "at_least") -> jax.Array:
    """Whether shaping is on after ``updates`` APF updates: updates >= warmup_updates
    (``rule="at_least"``) or updates > warmup_updates (``"more_than"``)."""
    if rule == "at_least":
        return updates >= warmup_updates
    if rule == "more_than":
        return updates > warmup_updates
    raise ValueError(f"warmup_rule={rule!r}; allowed values: {list(WARMUP_RULES)}")


def cell_targets(states: jax.Array, valid: jax.Array, is_good: jax.Array):
    """Targets over the occurrences of sampled trajectories, with static shapes.

    states: (N, Z) int cells; valid: (N,) bool; is_good: (N,) bool, all flattened over
    trajectories × time. Returns, in a sorted order, (cells (N, Z), target (N,),
    weight (N,), n_unique ()) where weight = 1 / (N_g + N_b) of the occurrence's cell
    (0 for invalid ones), so Σ weight = number of distinct cells.
    """
    chex.assert_rank(states, 2)
    chex.assert_shape([valid, is_good], states.shape[:1])
    n, dim = states.shape
    keys = jnp.where(valid[:, None], states, _SENTINEL)
    good = (valid & is_good).astype(jnp.int32)
    bad = (valid & ~is_good).astype(jnp.int32)
    sorted_ops = jax.lax.sort((*keys.T, good, bad), num_keys=dim)
    cells = jnp.stack(sorted_ops[:dim], axis=-1)
    good, bad = sorted_ops[dim], sorted_ops[dim + 1]
    starts = jnp.concatenate([jnp.ones((1,), bool), jnp.any(cells[1:] != cells[:-1], axis=-1)])
    segment = jnp.cumsum(starts) - 1
    n_good = jax.ops.segment_sum(good, segment, num_segments=n)[segment]
    n_bad = jax.ops.segment_sum(bad, segment, num_segments=n)[segment]
    total = n_good + n_bad
    ok = (good + bad) > 0
    safe = jnp.maximum(total, 1).astype(jnp.float32)
    target = (n_good - n_bad).astype(jnp.float32) / safe
    weight = jnp.where(ok, 1.0 / safe, 0.0)
    # an integer count: exact, whatever the batch shape (a float sum would not be)
    n_unique = jnp.sum(starts & ok).astype(jnp.float32)
    return cells, target, weight, n_unique


def gather_sample(queue: tq.Queue, idx, valid, is_good):
    """Flatten sampled entries into per-occurrence arrays for ``cell_targets``."""
    states = queue.states[idx]  # (n, T, Z)
    n, t, _ = states.shape
    in_traj = jnp.arange(t)[None, :] < queue.lengths[idx][:, None]
    occ_valid = (in_traj & valid[:, None]).reshape(-1)
    occ_good = jnp.broadcast_to(is_good[:, None], (n, t)).reshape(-1)
    return states.reshape(n * t, -1), occ_valid, occ_good


def loss_fn(params, net, cells, target, weight, n_unique, cell: float):
    """Mean over distinct cells of (Φ(z) − target)²."""
    err = potential(net, params, cells, cell) - target
    return jnp.sum(weight * err**2) / jnp.maximum(n_unique, 1.0)


def start_size(min_trajectories, good_batch: int, good_fraction):
    """Entries the queue must hold before APF updates start: ``min_trajectories``, or
    with ``"auto"`` good_batch / good_fraction (float32; traced when good_fraction is
    a run's hyperparameter), the authors' rule: 64 at 32 / 0.5, 128 at 32 / 0.25."""
    if min_trajectories == "auto":
        return good_batch / jnp.asarray(good_fraction, jnp.float32)
    return min_trajectories


def update(state: APFState, net, queue: tq.Queue, rng, *, enabled, good_fraction, n_good: int,
           n_bad: int, min_trajectories, cell: float, split: str = "top_fraction", adam: str = "optax"):
    """One APF update from the queue, or no change when ``enabled`` is false, the queue
    is short of ``start_size(min_trajectories, n_good, good_fraction)`` entries or it
    has no signal. ``split`` (``trajectory_queue.SPLITS``) sets the good / bad groups
    (``top_fraction``: exactly the top floor(count · good_fraction); ``ties_good``: the
    top ceil(count · good_fraction) and the entries tied with the last of them;
    ``exact_relabel``: the top floor, with drawn bad entries tied with the last good
    return relabelled good) and the no-signal rule (best return equals the worst; under
    ``exact_relabel`` best return equals that of the bad entry at the highest heap
    position). ``adam``: as given to ``init``. Returns (state, loss (), did_update ())."""
    idx, valid, is_good = tq.sample(queue, rng, n_good, n_bad, good_fraction, split)
    cells, target, weight, n_unique = cell_targets(*gather_sample(queue, idx, valid, is_good))
    loss, grads = jax.value_and_grad(loss_fn)(state.params, net, cells, target, weight, n_unique, cell)
    updates, opt_state = make_optimizer(adam).update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    start = start_size(min_trajectories, n_good, good_fraction)
    do = jnp.logical_and(enabled, tq.has_signal(queue, start, good_fraction, split))
    new = APFState(params, opt_state, state.updates + 1)
    state = select(do, new, state)
    return state, jnp.where(do, loss, 0.0), do


# ---------------------------------------------------------------------------- wrapper
class APF(NamedTuple):
    """APF around any agent: the training loop calls these and nothing else of APF.

    Per run (no run axis; ``hp`` is the run's HyperParams, ``on`` its () bool APF flag):

    init(rng (2,), hp) -> (APFState, memory)
        ``memory`` (the trajectory queue, with its heap order under
        ``apf.split: exact_relabel``) is read and written only at episode ends, so the
        loop can keep it out of its step loop.
    potential_state(obs (..., O)) -> z (..., state_dim) int32 cells
    shape(state, hp, on, z, z_next) -> F (...,): γ_F Φ(z') − Φ(z), or 0 while APF is
        off for the run or still warming up (``warmed_up`` under ``apf.warmup_rule``)
    shape_batch(state, hp, on, batch) -> batch: with ``apf.shaping: update`` the
        batch's reward becomes env_reward + F under the current Φ; otherwise unchanged
        (the reward was shaped when it was collected)
    end_episode(state, memory, hp, on, traj (T + 1, Z), steps (), env_return (), rng)
        -> (state, memory, loss ()): the episode's potential states (the first
        steps + 1 rows of traj) go into the queue, then one Φ update if APF is on
        and the queue has signal (loss 0 otherwise)
    """

    state_dim: int
    init: Callable
    potential_state: Callable
    shape: Callable
    shape_batch: Callable
    end_episode: Callable


def make(options, state_dim: int, horizon: int) -> APF:
    """The APF of ``options`` (the config's ``apf:`` section: its static fields; the
    numbers that may differ per run come in ``hp.apf``) over potential states of
    ``state_dim`` entries, for episodes of at most ``horizon`` steps."""
    net = Potential(tuple(options.hidden))
    dim, cell = state_dim, options.cell

    def init_(rng, hp):
        state = init(rng, net, dim, hp.apf.lr, options.adam)
        return state, tq.init(options.queue_capacity, horizon + 1, dim, tq.needs_heap(options.split))

    def z_of(obs):
        return potential_state(obs, dim, cell)

    def shape(state: APFState, hp, on, z, z_next):
        gate = on & warmed_up(state.updates, hp.apf.warmup_updates, options.warmup_rule)
        f = shaping(net, state.params, z, z_next, hp.apf.gamma_f, cell)
        return jnp.where(gate, f, 0.0)

    def shape_batch(state: APFState, hp, on, batch):
        if options.shaping != "update":
            return batch
        f = shape(state, hp, on, z_of(batch.obs), z_of(batch.next_obs))
        return batch._replace(reward=batch.env_reward + f)

    def end_episode(state: APFState, memory, hp, on, traj, steps, env_return, rng):
        memory = tq.insert(memory, env_return, traj, steps + 1)
        state, loss, _ = update(
            state, net, memory, rng, enabled=on, good_fraction=hp.apf.good_fraction,
            n_good=options.good_batch, n_bad=options.bad_batch, min_trajectories=options.min_trajectories, cell=cell,
            split=options.split, adam=options.adam,
        )
        return state, memory, loss

    return APF(dim, init_, z_of, shape, shape_batch, end_episode)
