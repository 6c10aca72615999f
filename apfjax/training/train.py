"""make_train(config): every run of an experiment as one jittable program.

A *run* is one agent variant (the algorithm with APF off, e.g. ``td3``, or on,
``apf_td3``) with one seed and one set of hyperparameters. The agent
(``agents.make``) and the APF wrapper (``apf.make``) are plug-ins: this loop calls
their functions only. All runs advance episode by episode together:

  episode = reset all worlds
            → lax.while_loop over steps while any run's episode is live
              (act, env step, shape, store, agent update: masked per run)
              once few runs are live, it goes on with a gathered sub-batch of
              them (``train.compaction``; see ``compaction.py``)
            → per run: APF's episode end (its memory, one Φ update)
  chunk   = lax.scan over episodes (one jitted call; the runner checkpoints between)

Random keys are derived from (run key, episode, step) rather than carried, so a
run's numbers do not depend on how long the other runs in its batch kept the loop
alive. Without compaction a run gives bitwise the same results alone, batched, or
sharded over devices on the CPU. Compaction steps a run at another row of another
batch size, which XLA may round differently in the last bit, so with it the numbers
are still reproducible but depend on the batch they ran in.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Protocol

import chex
import jax
import jax.numpy as jnp

import envs
from apfjax import agents, metric_names
from apfjax.core import apf, compaction, replay, schedule
from apfjax.config import Config
from apfjax.core.pytrees import select


class RunState(NamedTuple):
    """Everything one run carries between episodes (a leading run axis when batched)."""

    agent: Any
    apf: apf.APFState
    replay: replay.Replay
    apf_memory: Any  # APF's between-episode memory (not used by a step)
    key: jax.Array  # (2,) uint32, fixed per run
    episode: jax.Array  # () int32, episodes finished
    hp: Any  # hparams.stack's HyperParams
    apf_on: jax.Array  # () bool


class EpisodeMetrics(NamedTuple):
    """Per run and episode. Returns are sums of rewards over the steps taken."""

    env_return: jax.Array
    shaped_return: jax.Array
    length: jax.Array
    success: jax.Array
    collision: jax.Array
    final_distance: jax.Array
    apf_updates: jax.Array
    critic_loss: jax.Array  # mean over the episode's learning steps
    apf_loss: jax.Array
    finite: jax.Array  # False if any loss or return went NaN/inf


metric_names.check_fields(EpisodeMetrics._fields)  # its first fields are metrics.npz's arrays


class _StepCarry(NamedTuple):
    t: jax.Array
    k_steps: jax.Array  # (R, 2) per-run key of the episode's steps
    runs: RunState
    env_state: Any
    traj: jax.Array  # (R, T + 1, Z) potential states of the episode
    active: jax.Array  # (R,) episode still running
    final: dict  # (R,) success, collision, distance at each run's last real step
    env_return: jax.Array
    shaped_return: jax.Array
    length: jax.Array
    learn_steps: jax.Array
    critic_loss: jax.Array
    actor_loss: jax.Array


class Env(Protocol):
    """What this loop needs from an env (``envs.baxter_reach.BaxterReach`` is one).

    reset(rng (2,) key) -> state; step(state, action (A,) in [-1, 1]) -> state; both
    pure and vmappable. A state has ``obs`` (O,) float32, ``reward`` () float32,
    ``done`` () float32 (1.0 once terminated or truncated), ``metrics`` with
    ``success``, ``collision`` (0/1 floats) and ``distance`` (m), and
    ``info["terminated"]`` () bool. ``episode_limit``: steps before truncation."""

    observation_size: int
    action_size: int
    episode_limit: int

    def reset(self, rng: jax.Array) -> Any: ...

    def step(self, state: Any, action: jax.Array) -> Any: ...


class Train(NamedTuple):
    """init(keys (R, 2), hp (R,) HyperParams, apf_on (R,)) -> RunState with a leading (R,) axis.
    run_chunk(runs, n_episodes) -> (runs, EpisodeMetrics of shape (n_episodes, R)).
    Both are pure; ``run_chunk`` is meant to be jitted with n_episodes static.
    ``env`` and ``agent`` are the plug-ins they call."""

    init: Callable
    run_chunk: Callable
    env: Env
    agent: agents.Agent


def make_env(cfg: Config) -> Env:
    """The env of ``cfg.env`` (its whole options dataclass)."""
    return envs.make(cfg.env)


def agent_spec(cfg: Config) -> agents.AgentSpec:
    """What the agent of ``cfg`` is built from: the shared ``agent:`` section, its own
    section and ``train.adam_layout``."""
    return agents.AgentSpec(cfg.agent, cfg.own, cfg.train.adam_layout)


def make_train(cfg: Config) -> Train:
    """Build the pure init / run_chunk functions for the static part of ``cfg``."""
    env = make_env(cfg)
    agent = agents.make(agent_spec(cfg), env.observation_size, env.action_size)
    a_cfg = cfg.agent
    horizon = env.episode_limit
    shaper = apf.make(cfg.apf, cfg.apf_state_dim, horizon)
    dim = shaper.state_dim

    # ------------------------------------------------------------------ init
    def init_run(key, hp, apf_on) -> RunState:
        k_agent, k_apf = jax.random.split(jax.random.fold_in(key, 0x1A17))
        apf_state, apf_memory = shaper.init(k_apf, hp)
        return RunState(
            agent=agent.init(k_agent, hp),
            apf=apf_state,
            replay=replay.init(a_cfg.buffer_size, env.observation_size, env.action_size),
            apf_memory=apf_memory,
            key=key,
            episode=jnp.zeros((), jnp.int32),
            hp=hp,
            apf_on=jnp.asarray(apf_on, bool),
        )

    # ------------------------------------------------------------------ one step, one run
    z_of = shaper.potential_state

    def step_run(run: RunState, env_state, active, key):
        k_act, k_sample = jax.random.split(key)
        k_update = jax.random.fold_in(key, 7)  # for agents whose update samples
        obs = env_state.obs
        action = agent.act(run.agent, obs, k_act, run.hp, explore=True)
        nxt = env.step(env_state, action)
        z_next = z_of(nxt.obs)
        shaped = nxt.reward + shaper.shape(run.apf, run.hp, run.apf_on, z_of(obs), z_next)
        if a_cfg.done_quirk:
            terminal = shaped == 1.0
        else:
            terminal = nxt.info["terminated"]
        item = replay.Transition(obs, action, nxt.reward, shaped, nxt.obs, terminal.astype(jnp.float32))
        buffer = replay.add(run.replay, item, active)

        learn = active & (buffer.size >= a_cfg.batch_size)
        batch = replay.sample(buffer, k_sample, a_cfg.batch_size, env.observation_size, a_cfg.replay_sampling)
        batch = shaper.shape_batch(run.apf, run.hp, run.apf_on, batch)
        new_agent, info = agent.update(run.agent, batch, run.hp, learn, k_update)
        run = run._replace(agent=new_agent, replay=buffer)
        return run, nxt, z_next, nxt.reward, shaped, learn, info

    # ------------------------------------------------------------------ one episode, all runs
    def run_episode(runs: RunState):
        n = runs.episode.shape[0]
        ep_keys = jax.vmap(jax.random.fold_in)(runs.key, runs.episode)
        k_reset, k_steps, k_apf = jnp.moveaxis(jax.vmap(lambda k: jax.random.split(k, 3))(ep_keys), 1, 0)
        env_state = jax.vmap(env.reset)(k_reset)
        traj = jnp.zeros((n, horizon + 1, dim), jnp.int32).at[:, 0].set(z_of(env_state.obs))
        zeros = jnp.zeros((n,), jnp.float32)
        carry = _StepCarry(
            jnp.zeros((), jnp.int32), k_steps, runs, env_state, traj, jnp.ones((n,), bool), dict(env_state.metrics),
            zeros, zeros, jnp.zeros((n,), jnp.int32), jnp.zeros((n,), jnp.int32), zeros, zeros,
        )

        def live(c: _StepCarry):
            return (c.t < horizon) & jnp.any(c.active)

        def step_all(c: _StepCarry):
            keys = jax.vmap(jax.random.fold_in, (0, None))(c.k_steps, c.t)
            runs, env_state, z_next, reward, shaped, learn, info = jax.vmap(step_run)(
                c.runs, c.env_state, c.active, keys
            )
            # A finished run's world keeps stepping (cheaper than freezing its whole
            # mjx.Data); everything it produces is masked out below.
            on = c.active
            row = jnp.where(on[:, None], z_next, c.traj[:, c.t + 1])
            return _StepCarry(
                t=c.t + 1,
                k_steps=c.k_steps,
                runs=runs,
                env_state=env_state,
                traj=jax.lax.dynamic_update_index_in_dim(c.traj, row, c.t + 1, axis=1),
                active=on & (env_state.done == 0.0),
                final=select(on, env_state.metrics, c.final),
                env_return=c.env_return + jnp.where(on, reward, 0.0),
                shaped_return=c.shaped_return + jnp.where(on, shaped, 0.0),
                length=c.length + c.active.astype(jnp.int32),
                learn_steps=c.learn_steps + learn.astype(jnp.int32),
                critic_loss=c.critic_loss + jnp.where(learn, info["critic_loss"], 0.0),
                actor_loss=c.actor_loss + jnp.where(learn, info["actor_loss"], 0.0),
            )

        # APF's memory is not used by a step: keep it out of the loop (and its gathers).
        memory = runs.apf_memory
        carry = carry._replace(runs=runs._replace(apf_memory=None))
        c = compaction.step_until_done(carry, step_all, live, schedule.sizes(n, cfg.train.compaction))
        c = c._replace(runs=c.runs._replace(apf_memory=memory))
        chex.assert_shape(c.traj, (n, horizon + 1, dim))

        def finish(run: RunState, traj, length, ret, key):
            state, memory, loss = shaper.end_episode(run.apf, run.apf_memory, run.hp, run.apf_on, traj, length, ret, key)
            return run._replace(apf_memory=memory, apf=state, episode=run.episode + 1), loss

        runs, apf_loss = jax.vmap(finish)(c.runs, c.traj, c.length, c.env_return, k_apf)
        critic_loss = c.critic_loss / jnp.maximum(c.learn_steps, 1)
        finite = (
            jnp.isfinite(c.shaped_return) & jnp.isfinite(c.critic_loss)
            & jnp.isfinite(c.actor_loss) & jnp.isfinite(apf_loss)
        )
        metrics = EpisodeMetrics(
            env_return=c.env_return,
            shaped_return=c.shaped_return,
            length=c.length,
            success=c.final["success"] > 0,
            collision=c.final["collision"] > 0,
            final_distance=c.final["distance"],
            apf_updates=runs.apf.updates,
            critic_loss=critic_loss,
            apf_loss=apf_loss,
            finite=finite,
        )
        return runs, metrics

    # ------------------------------------------------------------------ one chunk
    def run_chunk(runs: RunState, n_episodes: int):
        with jax.default_matmul_precision(cfg.train.matmul_precision):
            return jax.lax.scan(lambda r, _: run_episode(r), runs, None, length=n_episodes)

    def init(keys, hp, apf_on):
        runs = jax.vmap(init_run)(keys, hp, apf_on)
        chex.assert_tree_shape_prefix(runs, (keys.shape[0],))
        return runs

    return Train(init, run_chunk, env, agent)


def train(cfg: Config, rng: jax.Array):
    """The whole experiment of ``cfg`` (agents × seeds, all episodes), in one call.

    Pure: ``jax.jit(train, static_argnums=0)(cfg, jax.random.PRNGKey(0))``. Seed i of
    every agent uses key fold_in(rng, train.seed + i) (the runner's rng is PRNGKey(0)). Returns (RunState (R,), EpisodeMetrics
    (episodes, R)) with runs ordered agent-major, as in ``experiment.Layout``.
    No checkpoints: for those (and progress, files, resume) use ``runner.train``.
    """
    from apfjax.training.experiment import make_layout, run_inputs

    program = make_train(cfg)
    runs = program.init(*run_inputs(make_layout([cfg]), rng))
    return program.run_chunk(runs, cfg.train.episodes)
