"""The agent contract (``Agent``, ``GreedyActor``) and the small pieces the agents share.

Everything outside ``apfjax/agents/`` learns about an agent from these types, its
module's ``CONFIG`` (and optional ``check``) and ``REGISTRY``: nothing else names an
algorithm or reads a field of an agent's state. An agent is built from an
``AgentSpec``, the values it reads, never from the whole config.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from apfjax.core.networks import Actor

# The info keys every update returns (an agent may add its own).
INFO_KEYS = ("critic_loss", "actor_loss", "q")


@dataclass(frozen=True)
class AgentSpec:
    """What an agent's ``make`` reads: the config's shared ``agent:`` section
    (``shared``: algorithm, network widths, exploration, Adam form, batch and buffer
    sizes, each a plain value), the agent's own section (``own``: an instance of its
    module's ``CONFIG``) and how the optimiser lays out its moments
    (``adam_layout``: ``train.adam_layout``, "leaves" or "flat")."""

    shared: Any
    own: Any
    adam_layout: str = "leaves"


class GreedyActor(NamedTuple):
    """An agent's greedy policy in the one form that ``actors.npz``, rollouts, render
    and the numpy export read: the params of ``networks.Actor(hidden, action_size)``
    (a ReLU MLP of ``Affine`` layers), whose tanh output is the greedy action, i.e.
    ``agent.act(state, obs, rng, hp, explore=False)`` up to float32 rounding.

    hidden: the MLP's hidden widths.
    params(state) -> that Actor's params, from one run's agent state (no run axis;
        callers vmap it). A deterministic actor's own params; a squashed Gaussian
        policy's params with the last layer cut to the mean's columns.
    """

    hidden: tuple
    params: Callable

    def module(self, action_size: int) -> Actor:
        """The flax module whose ``apply(params(state), obs)`` is the greedy action."""
        return Actor(tuple(self.hidden), action_size)


class Agent(NamedTuple):
    """An off-policy agent: three pure, jittable functions over its own state pytree,
    and what the code outside the training loop needs to know of it.

    The training loop and the APF wrapper use init, act and update only. Each function
    sees one run (no run axis); the loop vmaps them over the runs of a batch.

    ``hp`` is the run's ``hparams.HyperParams``: ``hp.agent`` holds the numbers of the
    shared ``agent:`` section (actor_lr, critic_lr, gamma, tau, epsilon, noise_sigma)
    and ``hp.own`` those of the agent's own section (its ``CONFIG``'s ``vmap=True``
    fields; absent when it has none), each a () array. Static fields of the own
    section are ``spec.own`` in ``make``. Neither depends on the name the agent is
    registered under.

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
        ``info``: dict of () float32 arrays, exactly the keys ``info_keys``.
    greedy: its ``GreedyActor``, or None if it has none. With one, training writes
        the final greedy actors to ``actors.npz`` and ``render`` and ``export`` take
        the run; without, ``actors.npz`` records that there is none and both refuse.
    info_keys: the keys of ``update``'s info, ``INFO_KEYS`` first:
          ``critic_loss``: the mean squared TD error (the mean over twin critics),
          ``actor_loss``: the actor's loss on the batch,
          ``q``: the mean of Q(s, a) over the batch (the first critic's),
        then the agent's own extras, listed in its module.

    The agent's module exports ``CONFIG``, the dataclass of its own config section
    (fields made with ``fields.setting``; ``vmap=True`` ones go into ``hp.own``), and
    ``make(spec, obs_size, action_size) -> Agent`` with ``spec`` an ``AgentSpec``;
    optionally ``check(section, name) -> str | None``, a one-line problem with its
    section (shown under the registered ``name``).
    """

    init: Callable
    act: Callable
    update: Callable
    greedy: GreedyActor | None = None
    info_keys: tuple = INFO_KEYS


def behaviour_action(exploration: str, action: jax.Array, rng: jax.Array, hp) -> jax.Array:
    """Behaviour action of a deterministic policy, by ``exploration``
    (``agent.exploration``): ``gaussian`` adds N(0, noise_sigma²) and clips to
    [-1, 1]; ``epsilon_greedy`` takes a uniform action in [-1, 1]^A with probability
    epsilon."""
    if exploration == "gaussian":
        noise = hp.agent.noise_sigma * jax.random.normal(rng, action.shape)
        return jnp.clip(action + noise, -1.0, 1.0)
    k_coin, k_uniform = jax.random.split(rng)
    random_action = jax.random.uniform(k_uniform, action.shape, minval=-1.0, maxval=1.0)
    return jnp.where(jax.random.uniform(k_coin) < hp.agent.epsilon, random_action, action)
