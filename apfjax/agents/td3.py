"""TD3 (Fujimoto, van Hoof & Meger, 2018) as pure functions: act and update.

Three changes to DDPG:
- twin critics Q1, Q2, both regressed on y = r + γ (1 − terminal) min_i Q̂_i(s', ã);
- target-policy smoothing: ã = clip(μ̂(s') + clip(ε, −c, c), −1, 1), ε ~ N(0, σ̃²),
  with ε = ``target_noise`` · normal(rng, (B, A)) drawn from the update's key;
- delayed updates: the critics learn every update; every ``policy_delay``-th one
  (the count includes it, as in the authors' code) the actor maximises Q1(s, μ(s))
  under the freshly updated critics and all targets move by Polyak averaging (τ).

The critic loss minimised is MSE(Q1) + MSE(Q2), as in the authors' code.
Exploration is DDPG's (``agent.exploration``). Config: the shared ``agent:`` section
and its own section (``td3:``, below). Info: critic_loss (mean of the two MSEs),
actor_loss (at the batch, computed every update, applied on delayed ones), q (mean
Q1), actor_step (1.0 when the actor and targets moved). Greedy actor: the actor itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from apfjax.agents.base import INFO_KEYS, Agent, AgentSpec, GreedyActor, behaviour_action
from apfjax.fields import setting
from apfjax.core.networks import Actor, Critic
from apfjax.core.optim import init_with_lr, make_optimizer, polyak
from apfjax.core.pytrees import select


@dataclass(frozen=True)
class TD3Config:
    target_noise: float = setting(0.2, vmap=True, low=0.0, doc="σ̃: std of the target-policy smoothing noise")
    noise_clip: float = setting(0.5, vmap=True, low=0.0, doc="c: the smoothing noise is clipped to [-c, c]")
    policy_delay: int = setting(2, vmap=True, low=1, doc="critic updates per actor and target update")


CONFIG = TD3Config


class TD3State(NamedTuple):
    actor: dict
    critics: tuple  # (Q1 params, Q2 params)
    target_actor: dict
    target_critics: tuple
    actor_opt: optax.OptState
    critic_opt: optax.OptState  # one Adam over both critics (elementwise: as two Adams)
    updates: jax.Array  # () int32, critic updates done


def make(spec: AgentSpec, obs_size: int, action_size: int) -> Agent:
    """TD3 for ``spec``: exploration and network sizes are static."""
    shared, layout = spec.shared, spec.adam_layout
    actor, critic = Actor(tuple(shared.actor_hidden), action_size), Critic(tuple(shared.critic_hidden))
    tx = make_optimizer(shared.adam, layout)

    def init(rng, hp) -> TD3State:
        k_actor, k_q1, k_q2 = jax.random.split(rng, 3)
        obs, act = jnp.zeros((obs_size,)), jnp.zeros((action_size,))
        pa = actor.init(k_actor, obs)
        pc = (critic.init(k_q1, obs, act), critic.init(k_q2, obs, act))
        oa, oc = init_with_lr(tx, pa, hp.agent.actor_lr), init_with_lr(tx, pc, hp.agent.critic_lr)
        return TD3State(pa, pc, pa, pc, oa, oc, jnp.zeros((), jnp.int32))

    def act(state: TD3State, obs, rng, hp, explore: bool):
        action = actor.apply(state.actor, obs)
        return behaviour_action(shared.exploration, action, rng, hp) if explore else action

    def update(state: TD3State, batch, hp, mask=True, rng=None):
        """One TD3 update; with ``mask`` false the state comes back unchanged, exactly."""
        if rng is None:
            raise ValueError("TD3's update samples the target-policy noise: pass rng")
        gamma, tau, h = hp.agent.gamma, hp.agent.tau, hp.own
        noise = jnp.clip(h.target_noise * jax.random.normal(rng, batch.action.shape), -h.noise_clip, h.noise_clip)
        next_action = jnp.clip(actor.apply(state.target_actor, batch.next_obs) + noise, -1.0, 1.0)
        next_q = jnp.minimum(*(critic.apply(p, batch.next_obs, next_action) for p in state.target_critics))
        y = jax.lax.stop_gradient(batch.reward + gamma * (1.0 - batch.terminal) * next_q)

        def critic_loss(params):
            q1, q2 = (critic.apply(p, batch.obs, batch.action) for p in params)
            mse1, mse2 = jnp.mean((q1 - y) ** 2), jnp.mean((q2 - y) ** 2)
            return mse1 + mse2, q1

        (c_loss, q1), c_grad = jax.value_and_grad(critic_loss, has_aux=True)(state.critics)
        c_upd, critic_opt = tx.update(c_grad, state.critic_opt, state.critics)
        critics = optax.apply_updates(state.critics, c_upd)
        updates = state.updates + 1

        def actor_loss(params):
            return -jnp.mean(critic.apply(critics[0], batch.obs, actor.apply(params, batch.obs)))

        a_loss, a_grad = jax.value_and_grad(actor_loss)(state.actor)
        a_upd, actor_opt = tx.update(a_grad, state.actor_opt, state.actor)
        delayed = TD3State(
            actor=optax.apply_updates(state.actor, a_upd),
            critics=critics,
            target_actor=None,
            target_critics=polyak(critics, state.target_critics, tau, layout),
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            updates=updates,
        )
        delayed = delayed._replace(target_actor=polyak(delayed.actor, state.target_actor, tau, layout))
        critic_only = state._replace(critics=critics, critic_opt=critic_opt, updates=updates)
        actor_step = updates % h.policy_delay == 0
        new = select(actor_step, delayed, critic_only)
        new = select(mask, new, state)
        info = {"critic_loss": 0.5 * c_loss, "actor_loss": a_loss, "q": jnp.mean(q1),
                "actor_step": actor_step.astype(jnp.float32)}
        return new, info

    greedy = GreedyActor(tuple(shared.actor_hidden), lambda state: state.actor)
    return Agent(init, act, update, greedy=greedy, info_keys=INFO_KEYS + ("actor_step",))
