"""SAC with automatic temperature (Haarnoja et al., 2018, "Soft Actor-Critic
Algorithms and Applications") as pure functions: act and update.

Policy: u = m(s) + σ(s) ε, ε ~ N(0, I), a = tanh(u), with log σ clipped to
[``log_std_min``, ``log_std_max``]; its log-density has the change-of-variables
correction log π(a|s) = Σ_j [log N(u_j; m_j, σ_j²) − log(1 − tanh²(u_j))].

One update, in this order:
- critics: y = r + γ (1 − terminal) (min_i Q̂_i(s', a') − α log π(a'|s')), a' ~ π(·|s');
  minimise MSE(Q1) + MSE(Q2);
- actor: minimise E[α log π(a|s) − min_i Q_i(s, a)], a ~ π(·|s) reparameterised, under
  the freshly updated critics;
- temperature: minimise J(α) = α · (H − H̄) with H = −mean log π(a|s) of the actor
  step's sample (before its update) and H̄ = ``target_entropy`` · |A| (−|A| by
  default); the parameter is log α;
- targets: Polyak averaging of the critics with rate τ (SAC keeps no target actor).

α in the critic and actor losses is the value before this update's temperature step.
The keys: k_next, k_pi = split(rng); a' from k_next, a from k_pi, each ε of shape (B, A).
``agent.exploration``, ``epsilon`` and ``noise_sigma`` are not used: SAC explores by
sampling its policy. Config: the shared ``agent:`` section (the actor and critic
learning rates, γ, τ, nets, batch) and its own section (``sac:``, below). Info:
critic_loss (mean of the two MSEs), actor_loss, q (mean Q1), temperature (α used),
temperature_loss, entropy (H). Greedy actor: tanh of the mean, i.e. the Gaussian
actor's MLP with its last layer cut to the mean's columns (``mean_actor``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from apfjax.agents.base import INFO_KEYS, Agent, AgentSpec, GreedyActor
from apfjax.fields import setting
from apfjax.core.networks import MLP, Critic
from apfjax.core.optim import init_with_lr, make_optimizer, polyak
from apfjax.core.pytrees import select


@dataclass(frozen=True)
class SACConfig:
    init_temperature: float = setting(1.0, vmap=True, low=0.0, low_open=True, doc="α at the start")
    temperature_lr: float = setting(3e-4, vmap=True, low=0.0, low_open=True, doc="Adam learning rate of log α")
    target_entropy: float = setting(-1.0, vmap=True, doc="target entropy per action dimension (H̄ = this × |A|)")
    log_std_min: float = setting(-20.0, doc="lower clip of the policy's log σ")
    log_std_max: float = setting(2.0, doc="upper clip of the policy's log σ")


CONFIG = SACConfig


def check(section: SACConfig, name: str) -> str | None:
    """A problem with the agent's section (registered as ``name``), as one line, or None."""
    if section.log_std_min >= section.log_std_max:
        return f"{name}.log_std_min={section.log_std_min} must be < {name}.log_std_max={section.log_std_max}"
    return None


class GaussianActor(nn.Module):
    """obs (..., O) -> (mean (..., A), log σ (..., A)) of the pre-tanh Gaussian."""

    hidden: Sequence[int]
    action_size: int
    log_std_min: float
    log_std_max: float

    @nn.compact
    def __call__(self, obs: jax.Array):
        out = MLP(self.hidden, 2 * self.action_size)(obs)
        mean, log_std = jnp.split(out, 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


def mean_actor(params: dict, action_size: int) -> dict:
    """A ``GaussianActor``'s params -> those of ``networks.Actor`` (same hidden widths)
    computing its mean: the last layer keeps the first ``action_size`` columns, the
    mean's (``GaussianActor`` splits its output into mean, then log σ)."""
    mlp = dict(params["params"]["MLP_0"])
    last = max(mlp, key=lambda n: int(n.rsplit("_", 1)[1]))
    mlp[last] = {"w": mlp[last]["w"][:, :action_size]}
    return {"params": {"MLP_0": mlp}}


def squashed_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """log π(tanh(u)) for pre-tanh u ~ N(mean, exp(log_std)²); (..., A) -> (...,).

    log(1 − tanh²(u)) is computed as 2 (log 2 − u − softplus(−2u)), exact and finite
    where 1 − tanh²(u) rounds to 0 in float32."""
    z = (u - mean) / jnp.exp(log_std)
    gauss = -0.5 * z**2 - log_std - 0.5 * math.log(2.0 * math.pi)
    log_det = 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gauss - log_det, axis=-1)


def sample(mean: jax.Array, log_std: jax.Array, rng: jax.Array):
    """(action tanh(u) (..., A), log π (...,)) for u = mean + σ ε, ε = normal(rng)."""
    u = mean + jnp.exp(log_std) * jax.random.normal(rng, mean.shape)
    return jnp.tanh(u), squashed_log_prob(u, mean, log_std)


class SACState(NamedTuple):
    actor: dict
    critics: tuple  # (Q1 params, Q2 params)
    target_critics: tuple
    log_alpha: jax.Array  # () float32
    actor_opt: optax.OptState
    critic_opt: optax.OptState  # one Adam over both critics (elementwise: as two Adams)
    alpha_opt: optax.OptState


def make(spec: AgentSpec, obs_size: int, action_size: int) -> Agent:
    """SAC for ``spec``: network sizes and the log σ clip are static."""
    shared, own, layout = spec.shared, spec.own, spec.adam_layout
    actor = GaussianActor(tuple(shared.actor_hidden), action_size, own.log_std_min, own.log_std_max)
    critic = Critic(tuple(shared.critic_hidden))
    tx = make_optimizer(shared.adam, layout)

    def init(rng, hp) -> SACState:
        k_actor, k_q1, k_q2 = jax.random.split(rng, 3)
        obs, act = jnp.zeros((obs_size,)), jnp.zeros((action_size,))
        pa = actor.init(k_actor, obs)
        pc = (critic.init(k_q1, obs, act), critic.init(k_q2, obs, act))
        log_alpha = jnp.log(jnp.asarray(hp.own.init_temperature, jnp.float32))
        return SACState(
            pa, pc, pc, log_alpha, init_with_lr(tx, pa, hp.agent.actor_lr),
            init_with_lr(tx, pc, hp.agent.critic_lr), init_with_lr(tx, log_alpha, hp.own.temperature_lr),
        )

    def act(state: SACState, obs, rng, hp, explore: bool):
        mean, log_std = actor.apply(state.actor, obs)
        return sample(mean, log_std, rng)[0] if explore else jnp.tanh(mean)

    def min_q(params, obs, action):
        return jnp.minimum(*(critic.apply(p, obs, action) for p in params))

    def update(state: SACState, batch, hp, mask=True, rng=None):
        """One SAC update; with ``mask`` false the state comes back unchanged, exactly."""
        if rng is None:
            raise ValueError("SAC's update samples actions: pass rng")
        gamma, tau = hp.agent.gamma, hp.agent.tau
        k_next, k_pi = jax.random.split(rng)
        alpha = jnp.exp(state.log_alpha)

        next_action, next_logp = sample(*actor.apply(state.actor, batch.next_obs), k_next)
        next_v = min_q(state.target_critics, batch.next_obs, next_action) - alpha * next_logp
        y = jax.lax.stop_gradient(batch.reward + gamma * (1.0 - batch.terminal) * next_v)

        def critic_loss(params):
            q1, q2 = (critic.apply(p, batch.obs, batch.action) for p in params)
            return jnp.mean((q1 - y) ** 2) + jnp.mean((q2 - y) ** 2), q1

        (c_loss, q1), c_grad = jax.value_and_grad(critic_loss, has_aux=True)(state.critics)
        c_upd, critic_opt = tx.update(c_grad, state.critic_opt, state.critics)
        critics = optax.apply_updates(state.critics, c_upd)

        def actor_loss(params):
            action, logp = sample(*actor.apply(params, batch.obs), k_pi)
            return jnp.mean(alpha * logp - min_q(critics, batch.obs, action)), logp

        (a_loss, logp), a_grad = jax.value_and_grad(actor_loss, has_aux=True)(state.actor)
        a_upd, actor_opt = tx.update(a_grad, state.actor_opt, state.actor)
        entropy = -jnp.mean(jax.lax.stop_gradient(logp))

        target_entropy = hp.own.target_entropy * action_size

        def temperature_loss(log_alpha):
            return jnp.exp(log_alpha) * (entropy - target_entropy)

        t_loss, t_grad = jax.value_and_grad(temperature_loss)(state.log_alpha)
        t_upd, alpha_opt = tx.update(t_grad, state.alpha_opt, state.log_alpha)

        new = SACState(
            actor=optax.apply_updates(state.actor, a_upd),
            critics=critics,
            target_critics=polyak(critics, state.target_critics, tau, layout),
            log_alpha=optax.apply_updates(state.log_alpha, t_upd),
            actor_opt=actor_opt,
            critic_opt=critic_opt,
            alpha_opt=alpha_opt,
        )
        new = select(mask, new, state)
        info = {"critic_loss": 0.5 * c_loss, "actor_loss": a_loss, "q": jnp.mean(q1), "temperature": alpha,
                "temperature_loss": t_loss, "entropy": entropy}
        return new, info

    greedy = GreedyActor(tuple(shared.actor_hidden), lambda state: mean_actor(state.actor, action_size))
    info_keys = INFO_KEYS + ("temperature", "temperature_loss", "entropy")
    return Agent(init, act, update, greedy=greedy, info_keys=info_keys)
