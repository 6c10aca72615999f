"""Greedy episodes in the MJX env: one ``lax.scan`` per episode, shared by rendering,
export checks, the greedy evaluation of a run's final policies and ``evaluate``.

A greedy action has no exploration noise: ``agent.act(state, obs, rng, hp,
explore=False)`` (a deterministic actor's output, SAC's tanh of its mean), or
``networks.Actor`` on a saved actor's parameters (``actors.npz``). An episode runs the
env's whole time limit in one ``lax.scan``; the steps after it ended are computed but
lie past its last real step.

The greedy evaluation rolls out every run's final policy over a fixed set of goals:
goal g resets the env with fold_in(PRNGKey(EVALUATION_GOAL_SEED), g), a key that does
not depend on ``train.seed``, so every run of one env config (and every pooled part of
a run) meets the same goals. ``env.goal: box`` gets BOX_GOALS goals, ``fixed`` its one
goal. The env is deterministic, so one episode per goal tells all. ``evaluate``
(``evaluate_actors``) rolls out saved actors towards the first N goals of the same key
sequence (``goal_keys``).
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from apfjax import config, run_files
from apfjax.policies import actors as policy
from apfjax.core.networks import Actor

EVALUATION_GOAL_SEED = 20_250_925  # any fixed number; not a training seed id
BOX_GOALS = 100  # goals of the greedy evaluation when env.goal is "box"


def run_config(run_dir: str) -> config.Config:
    """The config a run directory was trained with (its ``config.yaml``)."""
    return run_files.read_config(run_dir)


def episode(env, act: Callable[[jax.Array], jax.Array], key: jax.Array, record: Callable[[Any, jax.Array], Any]):
    """One episode of ``env`` from ``env.reset(key)``, acting with ``act(obs) ->
    action``, over the env's whole episode limit T in one ``lax.scan``. ``env`` is one
    world (obs (O,), key (2,)) or a ``Worlds`` batch of N (obs (N, O), keys (N, 2)).

    ``record(next_state, action)`` picks what to keep of each step. Returns (first
    state, the records stacked over steps (T, ...), last: int32 index of the episode's
    last real step, the first at which it terminated or was truncated, () or (N,))."""
    first = env.reset(key)

    def body(state, _):
        action = act(state.obs)
        nxt = env.step(state, action)
        return nxt, (record(nxt, action), nxt.done > 0)

    _, (records, done) = jax.lax.scan(body, first, None, length=env.episode_limit)
    last = jnp.where(done.any(0), jnp.argmax(done, 0), env.episode_limit - 1).astype(jnp.int32)
    return first, records, last


class Worlds:
    """N worlds of ``env`` stepped together (vmapped reset and step), for ``episode``.
    One vmap over all the worlds of a call traces the env once at one batch level,
    about half the tracing time of a vmap nested in another."""

    def __init__(self, env):
        self.env, self.episode_limit = env, env.episode_limit

    def reset(self, keys):
        return jax.vmap(self.env.reset)(keys)

    def step(self, states, actions):
        return jax.vmap(self.env.step)(states, actions)


_ENVS: dict = {}


def _env(cfg: config.Config):
    """The MJX env of ``cfg.env``, built once per process (building one takes a second)."""
    if cfg.env not in _ENVS:
        from apfjax.training.train import make_env

        _ENVS[cfg.env] = make_env(cfg)
    return _ENVS[cfg.env]


# ------------------------------------------------------------------ saved actors (render, export)
_COMPILED: dict = {}


def _record_all(nxt, action):
    return (nxt.data.qpos, nxt.info["tip"], nxt.metrics["distance"], nxt.reward, nxt.obs, action,
            nxt.metrics["success"], nxt.metrics["collision"])


def _stacked_params(actors):
    """The actors' parameters stacked on a leading actor axis (N, ...)."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *[a.params for a in actors])


def _program(cfg: config.Config, hidden: tuple, action_size: int):
    """jit(params (N, ...), keys (K, 2)) -> per actor and episode (first state's fields,
    records, last step), cached per env config and actor sizes."""
    key = (cfg.env, hidden, action_size)
    if key in _COMPILED:
        return _COMPILED[key]
    env = _env(cfg)
    net = Actor(tuple(hidden), action_size)

    def one(params, key):
        s0, records, last = episode(env, lambda obs: net.apply(params, obs), key, _record_all)
        return (s0.data.qpos, s0.info["tip"], s0.metrics["distance"], s0.obs, s0.info["goal"]), records, last

    fn = jax.jit(jax.vmap(jax.vmap(one, (None, 0)), (0, None)))
    _COMPILED[key] = fn
    return fn


def greedy_episodes_many(cfg: config.Config, actors, n_episodes: int = 1, goal_seed: int = 0) -> list[dict]:
    """``greedy_episodes`` for several actors of one size in one call (one compile)."""
    first = actors[0]
    params = _stacked_params(actors)
    keys = jax.vmap(lambda k: jax.random.fold_in(jax.random.PRNGKey(goal_seed), k))(jnp.arange(n_episodes))
    head, tr, last = _program(cfg, tuple(first.hidden), first.action_size)(params, keys)
    head = [np.asarray(x) for x in head]
    qpos, tip, dist, rew, obs, act, succ, coll = (np.asarray(x) for x in tr)
    last = np.asarray(last)
    out = []
    for i in range(len(actors)):
        length, rows = last[i] + 1, np.arange(n_episodes)

        def cat(first, rest):
            return np.concatenate([first[:, None], rest], axis=1)

        out.append({
            "qpos": cat(head[0][i], qpos[i]),
            "tip": cat(head[1][i], tip[i]),
            "goal": head[4][i],
            "distance": cat(head[2][i], dist[i]),
            "reward": cat(np.zeros((n_episodes,), np.float32), rew[i]),
            "obs": cat(head[3][i], obs[i]),
            "action": act[i],
            "length": length.astype(np.int32),
            "success": succ[i][rows, last[i]] > 0,
            "collision": coll[i][rows, last[i]] > 0,
            "env_return": np.array([rew[i][k, : length[k]].sum() for k in rows], np.float32),
        })
    return out


def greedy_episodes(cfg: config.Config, actor: policy.RunActor, n_episodes: int = 1, goal_seed: int = 0) -> dict:
    """Roll out ``n_episodes`` greedy episodes; episode k resets with key
    fold_in(PRNGKey(goal_seed), k) (it draws the goal in ``env.goal = "box"``).

    Returns numpy arrays, T = the env's episode limit:
      qpos (K, T + 1, nq) rad, tip (K, T + 1, 3) origin frame m, goal (K, 3),
      distance (K, T + 1) m, reward (K, T + 1) (0 at t = 0), obs (K, T + 1, O),
      action (K, T, 3), length (K,) steps taken, success / collision (K,) bool,
      env_return (K,) sum of rewards over the steps taken.
    """
    return greedy_episodes_many(cfg, [actor], n_episodes, goal_seed)[0]


# ------------------------------------------------------------------ greedy evaluation of a run's agents
def evaluation_goal_count(cfg: config.Config) -> int:
    """Goals of the greedy evaluation: BOX_GOALS for ``env.goal: box``, else 1."""
    return BOX_GOALS if cfg.env.goal == "box" else 1


def evaluation_goal_keys(cfg: config.Config) -> jax.Array:
    """(G, 2) uint32 reset keys of the greedy evaluation's goals (see the module doc)."""
    return goal_keys(evaluation_goal_count(cfg))


def goal_keys(n: int) -> jax.Array:
    """(n, 2) uint32 reset keys fold_in(PRNGKey(EVALUATION_GOAL_SEED), g), g < n: the
    greedy evaluation's goals are the first ``evaluation_goal_count`` of them."""
    base = jax.random.PRNGKey(EVALUATION_GOAL_SEED)
    return jax.vmap(lambda g: jax.random.fold_in(base, g))(jnp.arange(n))


def evaluation_goals(cfg: config.Config) -> np.ndarray:
    """(G, 3) the greedy evaluation's goals, origin frame, m."""
    env = _env(cfg)
    return np.asarray(jax.vmap(env.sample_goal)(evaluation_goal_keys(cfg)))


_EVALUATORS: dict = {}


def _evaluator_key(cfg: config.Config):
    """What the evaluation program depends on: the env, the agent's own sections and
    the matmul precision (not the APF or replay settings, nor the episodes)."""
    keyed = config.program_key(cfg)
    return keyed.env, keyed.agent, keyed.own, cfg.train.matmul_precision


# XLA:CPU (jaxlib 0.10) stalls, idle, when one call steps about 1,800 or more
# dynamic-mode worlds at once (1,536 ran); a CPU evaluation steps at most this many
# at a time, one block of runs after another. Other backends step all at once.
CPU_WORLDS_PER_BLOCK = 1024


def _runs_per_block(n_runs: int, n_goals: int) -> int:
    if jax.default_backend() != "cpu":
        return n_runs
    return max(1, min(n_runs, CPU_WORLDS_PER_BLOCK // n_goals))


def _in_blocks(block: Callable, runs, goal_keys: jax.Array):
    """``block(runs, goal_keys)`` -> a tuple of (R, G) arrays, for R runs (a pytree with
    a leading run axis), called on blocks of ``_runs_per_block`` runs in a ``lax.map``
    when one call would step too many worlds (the last block padded with copies of the
    last run, dropped here)."""
    n_runs, n_goals = jax.tree.leaves(runs)[0].shape[0], goal_keys.shape[0]
    per_block = _runs_per_block(n_runs, n_goals)
    if per_block == n_runs:
        return block(runs, goal_keys)
    n_blocks = -(-n_runs // per_block)
    pad = n_blocks * per_block - n_runs

    def blocks(x):
        x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        return x.reshape((n_blocks, per_block) + x.shape[1:])

    outs = jax.lax.map(lambda b: block(b, goal_keys), jax.tree.map(blocks, runs))
    return tuple(o.reshape((-1, n_goals) + o.shape[3:])[:n_runs] for o in outs)


def _runs_on_worlds(env, act_runs, outcome, n_runs: int, goal_keys):
    """R runs' greedy episodes over G goals as one batch of R × G worlds (run-major).
    ``act_runs``: observations (R, G, O) -> actions (R, G, A), each run acting on its G
    worlds; ``outcome(next_state, action)``: what to record per step. Returns (the
    records, each (T, R × G, ...); last step index (R × G,); the world index
    ``arange(R × G)``, to read each world's records at its last step)."""
    n_goals = goal_keys.shape[0]
    keys = jnp.broadcast_to(goal_keys, (n_runs, n_goals, 2)).reshape(n_runs * n_goals, 2)

    def act(obs):  # (R × G, O) -> (R × G, A)
        return act_runs(obs.reshape(n_runs, n_goals, -1)).reshape(n_runs * n_goals, -1)

    _, records, last = episode(Worlds(env), act, keys, outcome)
    return records, last, jnp.arange(n_runs * n_goals)


def _evaluator(cfg: config.Config):
    """jit(agent states (R, ...), hp (R,), goal keys (G, 2)) -> (success (R, G) bool,
    final distance (R, G) m), cached per ``_evaluator_key``. The R × G episodes step
    as one batch of worlds (on the CPU, blocks of runs of at most CPU_WORLDS_PER_BLOCK
    worlds, in a ``lax.map``); each run's agent acts on its G observations."""
    from apfjax import agents
    from apfjax.training.train import agent_spec

    key = _evaluator_key(cfg)
    if key in _EVALUATORS:
        return _EVALUATORS[key]
    env = _env(cfg)
    agent = agents.make(agent_spec(cfg), env.observation_size, env.action_size)
    unused = jax.random.PRNGKey(0)  # a greedy action draws nothing

    def outcome(next_state, action):
        return next_state.metrics["success"], next_state.metrics["distance"]

    def block(agent_state, hp, goal_keys):  # R runs' greedy episodes as one batch of R × G worlds
        def greedy(state, run_hp, obs):  # one run's actions (G, A) for its worlds' obs (G, O)
            return jax.vmap(lambda o: agent.act(state, o, unused, run_hp, explore=False))(obs)

        n_runs = jax.tree.leaves(hp)[0].shape[0]
        (success, distance), last, world = _runs_on_worlds(
            env, lambda obs: jax.vmap(greedy)(agent_state, hp, obs), outcome, n_runs, goal_keys)
        shape = (n_runs, goal_keys.shape[0])
        return (success[last, world] > 0).reshape(shape), distance[last, world].reshape(shape)

    def evaluate(agent_state, hp, goal_keys):
        with jax.default_matmul_precision(cfg.train.matmul_precision):
            return _in_blocks(lambda runs, keys: block(*runs, keys), (agent_state, hp), goal_keys)

    fn = jax.jit(evaluate)
    _EVALUATORS[key] = fn
    return fn


def evaluate_agents(cfg: config.Config, agent_state, hp) -> tuple[np.ndarray, np.ndarray]:
    """Greedy episodes of R runs' agents over the evaluation goals of ``cfg``, in one
    jitted call. ``agent_state``: the agents' states with a leading run axis (R, ...),
    e.g. ``RunState.agent`` of a batch; ``hp``: their HyperParams (R,). Returns numpy
    (success (R, G) bool: the episode ended at the goal, final_distance (R, G) float32:
    tip-goal distance after its last step, m)."""
    return evaluate_shards(cfg, [(agent_state, hp)])


def evaluate_shards(cfg: config.Config, shards) -> tuple[np.ndarray, np.ndarray]:
    """``evaluate_agents`` of a batch given as pieces ``[(agent_state, hp), ...]`` (e.g.
    one per device, ``parallel.device_shards``): one call per piece, all dispatched
    before any is read, results concatenated in order along the run axis."""
    fn, keys = _evaluator(cfg), evaluation_goal_keys(cfg)
    outs = [fn(agent_state, hp, keys) for agent_state, hp in shards]
    success = np.concatenate([np.asarray(s) for s, _ in outs])
    distance = np.concatenate([np.asarray(d, np.float32) for _, d in outs])
    return success, distance


# ------------------------------------------------------------------ greedy episodes of saved actors (evaluate)
_ACTOR_EVALUATORS: dict = {}


def _actor_evaluator(cfg: config.Config, hidden: tuple, action_size: int):
    """jit(actor params (R, ...), goal keys (G, 2)) -> (env_return, success, final
    distance, length), each (R, G): the R × G greedy episodes of R saved actors
    (``networks.Actor``) as one batch of worlds (blocks of runs on the CPU, as
    ``_evaluator``), cached per env config, actor sizes and matmul precision."""
    key = (cfg.env, tuple(hidden), action_size, cfg.train.matmul_precision)
    if key in _ACTOR_EVALUATORS:
        return _ACTOR_EVALUATORS[key]
    env = _env(cfg)
    net = Actor(tuple(hidden), action_size)

    def outcome(next_state, action):
        return next_state.reward, next_state.metrics["success"], next_state.metrics["distance"]

    def block(params, goal_keys):
        per_run = jax.vmap(lambda p, o: jax.vmap(lambda x: net.apply(p, x))(o))  # each run's actor on its worlds
        n_runs = jax.tree.leaves(params)[0].shape[0]
        (reward, success, distance), last, world = _runs_on_worlds(
            env, lambda obs: per_run(params, obs), outcome, n_runs, goal_keys)
        taken = jnp.arange(env.episode_limit)[:, None] <= last[None, :]  # (T, R × G) steps of the episode
        shape = (n_runs, goal_keys.shape[0])
        return (jnp.where(taken, reward, 0.0).sum(0).reshape(shape), (success[last, world] > 0).reshape(shape),
                distance[last, world].reshape(shape), (last + 1).reshape(shape))

    def evaluate(params, goal_keys):
        with jax.default_matmul_precision(cfg.train.matmul_precision):
            return _in_blocks(block, params, goal_keys)

    fn = jax.jit(evaluate)
    _ACTOR_EVALUATORS[key] = fn
    return fn


def evaluate_actors(cfg: config.Config, actors, n_episodes: int) -> dict:
    """Greedy episodes of saved actors (``actors.RunActor``s of one size, e.g. from
    ``actors.npz``) in the env of ``cfg``: episode k of every actor resets with
    ``goal_keys(n_episodes)[k]`` (so with ``env.goal: box`` its goals are the greedy
    evaluation's, for k < BOX_GOALS). One jitted call. Returns numpy arrays (R,
    n_episodes): env_return (sum of the rewards over the steps taken), success (bool:
    the episode ended at the goal), final_distance (m, after the last step), length
    (steps taken)."""
    first = actors[0]
    params = _stacked_params(actors)
    fn = _actor_evaluator(cfg, tuple(first.hidden), first.action_size)
    ret, success, distance, length = fn(params, goal_keys(n_episodes))
    return {"env_return": np.asarray(ret, np.float32), "success": np.asarray(success, bool),
            "final_distance": np.asarray(distance, np.float32), "length": np.asarray(length, np.int32)}
