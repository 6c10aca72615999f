"""DDPG (Lillicrap et al., 2016) as pure functions: act and update.

Critic: minimise (Q(s, a) − y)² with y = r + γ (1 − terminal) Q̂(s', μ̂(s')).
Actor: maximise Q(s, μ(s)) under the freshly updated critic. Targets track the
online networks by Polyak averaging with rate τ after every update.

Config: only the shared ``agent:`` section (its own section has no fields).
Info: critic_loss, actor_loss, q. Greedy actor: the actor itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from apfjax.agents.base import Agent, AgentSpec, GreedyActor, behaviour_action
from apfjax.core.networks import Actor, Critic
from apfjax.core.optim import init_with_lr, make_optimizer, polyak
from apfjax.core.pytrees import select


@dataclass(frozen=True)
class DDPGConfig:
    """DDPG has no fields beyond the shared ``agent:`` section."""


CONFIG = DDPGConfig


class DDPGState(NamedTuple):
    actor: dict
    critic: dict
    target_actor: dict
    target_critic: dict
    actor_opt: optax.OptState
    critic_opt: optax.OptState


def make(spec: AgentSpec, obs_size: int, action_size: int) -> Agent:
    """DDPG for ``spec``: exploration and network sizes are static."""
    shared = spec.shared
    actor, critic = Actor(tuple(shared.actor_hidden), action_size), Critic(tuple(shared.critic_hidden))
    layout = spec.adam_layout
    tx = make_optimizer(shared.adam, layout)

    def init(rng, hp) -> DDPGState:
        k_actor, k_critic = jax.random.split(rng)
        obs, act = jnp.zeros((obs_size,)), jnp.zeros((action_size,))
        pa, pc = actor.init(k_actor, obs), critic.init(k_critic, obs, act)
        oa, oc = init_with_lr(tx, pa, hp.agent.actor_lr), init_with_lr(tx, pc, hp.agent.critic_lr)
        return DDPGState(pa, pc, pa, pc, oa, oc)

    def act(state: DDPGState, obs, rng, hp, explore: bool):
        action = actor.apply(state.actor, obs)
        return behaviour_action(shared.exploration, action, rng, hp) if explore else action

    def update(state: DDPGState, batch, hp, mask=True, rng=None):
        """One DDPG update; with ``mask`` false the state comes back unchanged, exactly.

        The mask selects between the whole new and old state. (Folding it into the
        update, params + mask·Δ, measured no faster on an H100 and made XLA:CPU round
        a lone run differently from a batched one.)"""
        del rng  # deterministic
        gamma, tau = hp.agent.gamma, hp.agent.tau
        next_q = critic.apply(state.target_critic, batch.next_obs, actor.apply(state.target_actor, batch.next_obs))
        y = jax.lax.stop_gradient(batch.reward + gamma * (1.0 - batch.terminal) * next_q)

        def critic_loss(params):
            q = critic.apply(params, batch.obs, batch.action)
            return jnp.mean((q - y) ** 2), q

        (c_loss, q), c_grad = jax.value_and_grad(critic_loss, has_aux=True)(state.critic)
        c_upd, critic_opt = tx.update(c_grad, state.critic_opt, state.critic)
        critic_params = optax.apply_updates(state.critic, c_upd)

        def actor_loss(params):
            return -jnp.mean(critic.apply(critic_params, batch.obs, actor.apply(params, batch.obs)))

        a_loss, a_grad = jax.value_and_grad(actor_loss)(state.actor)
        a_upd, actor_opt = tx.update(a_grad, state.actor_opt, state.actor)
        actor_params = optax.apply_updates(state.actor, a_upd)

        new = DDPGState(
            actor=actor_params,
            critic=critic_params,
            target_actor=polyak(actor_params, state.target_actor, tau, layout),
            target_critic=polyak(critic_params, state.target_critic, tau, layout),
            actor_opt=actor_opt,
            critic_opt=critic_opt,
        )
        new = select(mask, new, state)
        return new, {"critic_loss": c_loss, "actor_loss": a_loss, "q": jnp.mean(q)}

    return Agent(init, act, update, greedy=GreedyActor(tuple(shared.actor_hidden), lambda state: state.actor))
