"""Greedy episodes of a saved actor in the MJX env (for rendering, export checks, peers).

The actor acts without exploration noise: action = actor(obs), as ``agent.act`` with
``explore=False``. Episodes run the env's whole time limit in one ``lax.scan``; the
steps after an episode ended are computed but lie past ``length``.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import numpy as np

from apfjax import config
from apfjax.policies import actors as policy
from apfjax.core.networks import Actor


def run_config(run_dir: str) -> config.Config:
    """The config a run directory was trained with (its ``config.yaml``)."""
    path = os.path.join(run_dir, "config.yaml")
    return config.load(path)


_COMPILED: dict = {}


def _program(cfg: config.Config, hidden: tuple, action_size: int):
    """jit(params (N, ...), keys (K, 2)) -> per actor and episode (first state, scan
    outputs), cached per env config and actor sizes."""
    from apfjax.training.train import make_env

    key = (cfg.env, hidden, action_size)
    if key in _COMPILED:
        return _COMPILED[key]
    env = make_env(cfg)
    net = Actor(tuple(hidden), action_size)

    def one(params, key):
        s0 = env.reset(key)

        def body(s, _):
            a = net.apply(params, s.obs)
            n = env.step(s, a)
            out = (n.data.qpos, n.info["tip"], n.metrics["distance"], n.reward, n.done, n.obs, a,
                   n.metrics["success"], n.metrics["collision"])
            return n, out

        _, tr = jax.lax.scan(body, s0, None, length=env.episode_limit)
        return (s0.data.qpos, s0.info["tip"], s0.metrics["distance"], s0.obs, s0.info["goal"]), tr

    fn = jax.jit(jax.vmap(jax.vmap(one, (None, 0)), (0, None)))
    _COMPILED[key] = fn
    return fn


def greedy_episodes_many(cfg: config.Config, actors, n_episodes: int = 1, goal_seed: int = 0) -> list[dict]:
    """``greedy_episodes`` for several actors of one size in one call (one compile)."""
    first = actors[0]
    params = jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *[a.params for a in actors])
    keys = jax.vmap(lambda k: jax.random.fold_in(jax.random.PRNGKey(goal_seed), k))(jnp.arange(n_episodes))
    head, tr = _program(cfg, tuple(first.hidden), first.action_size)(params, keys)
    head = [np.asarray(x) for x in head]
    qpos, tip, dist, rew, done, obs, act, succ, coll = (np.asarray(x) for x in tr)
    out = []
    for i in range(len(actors)):
        d = done[i] > 0
        length = np.where(d.any(1), d.argmax(1) + 1, d.shape[1])
        last, rows = length - 1, np.arange(n_episodes)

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
            "success": succ[i][rows, last] > 0,
            "collision": coll[i][rows, last] > 0,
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
