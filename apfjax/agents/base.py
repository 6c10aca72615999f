"""The agent contract (``Agent``) and the small pieces the agents share."""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp


class Agent(NamedTuple):
    """An off-policy agent: three pure, jittable functions over its own state pytree.

    The training loop and the APF wrapper use nothing else. Each function sees one
    run (no run axis); the loop vmaps them over the runs of a batch.

    ``hp`` is the run's ``hparams.HyperParams``: ``hp.agent`` holds the numbers of the
    shared ``agent:`` section (actor_lr, critic_lr, gamma, tau, epsilon, noise_sigma)
    and ``hp.<algorithm>`` those of the agent's own section, each a () array.

    init(rng (2,) key, hp) -> state
    act(state, obs (O,), rng (2,) key, hp, explore: bool) -> action (A,) in [-1, 1]
        ``explore`` is a Python bool: False gives the greedy action (the deterministic
        policy's output, or tanh of a Gaussian policy's mean), True the behaviour
        action used to collect experience.
    update(state, batch, hp, mask=True, rng=None) -> (state, info)
        ``batch``: ``replay.Transition`` with a leading (B,) axis; the agent learns from
        ``batch.reward`` (already shaped when APF is on) and ``batch.terminal``.
        ``mask``: () bool; false must return the state unchanged, bitwise (a step the
        run did not take). ``rng``: (2,) key for the update's own sampling (TD3's
        target-policy noise, SAC's actions); agents that do not sample ignore it.
        ``info``: dict of () float32 arrays with at least
          ``critic_loss``: the mean squared TD error (the mean over twin critics),
          ``actor_loss``: the actor's loss on the batch,
          ``q``: the mean of Q(s, a) over the batch (the first critic's),
        plus the agent's own extras, listed in its module.

    The agent's module exports ``CONFIG``, the dataclass of its own config section
    (fields made with ``fields.setting``; ``vmap=True`` ones go into ``hp``), and
    ``make(cfg, obs_size, action_size) -> Agent`` with ``cfg`` the whole ``Config``;
    optionally ``check(section) -> str | None``, a one-line problem with its section.
    """

    init: Callable
    act: Callable
    update: Callable


def behaviour_action(cfg, action: jax.Array, rng: jax.Array, hp) -> jax.Array:
    """Behaviour action of a deterministic policy, by ``cfg.agent.exploration``:
    ``gaussian`` adds N(0, noise_sigma²) and clips to [-1, 1]; ``epsilon_greedy``
    takes a uniform action in [-1, 1]^A with probability epsilon."""
    if cfg.agent.exploration == "gaussian":
        noise = hp.agent.noise_sigma * jax.random.normal(rng, action.shape)
        return jnp.clip(action + noise, -1.0, 1.0)
    k_coin, k_uniform = jax.random.split(rng)
    random_action = jax.random.uniform(k_uniform, action.shape, minval=-1.0, maxval=1.0)
    return jnp.where(jax.random.uniform(k_coin) < hp.agent.epsilon, random_action, action)
