"""The final actor of every run, kept small: ``actors.npz`` in the run directory.

A run directory's checkpoints hold the whole train state (replay buffers, critics,
optimiser moments, APF queues); the actors alone are what ``render`` and ``export``
need, so the runner also writes them here at the end of training.

Layout of ``actors.npz`` (numpy only, ``allow_pickle=False``):

  meta                      JSON string: format, algorithm, actor_hidden, obs_size,
                            action_size, agents, seeds, episodes_done, env options
  <agent>/<seed>/<path>     float32 array of one actor parameter, ``path`` being its
                            flax tree path, e.g. ``params/MLP_0/Affine_0/w``

Each ``w`` is an (padded_rows(in), out) matrix [kernel; bias; zero rows] (see
``networks.Affine``); the greedy action is tanh of the MLP's output.
"""

from __future__ import annotations

import json
import os
from typing import NamedTuple

import numpy as np

FILE = "actors.npz"
FORMAT = 1
# Algorithms whose actor is the deterministic tanh MLP that ``numpy_act`` computes
# (sac's actor outputs a mean and a log σ per action, 2 × action_size numbers).
GREEDY_ALGORITHMS = ("ddpg", "td3")


class RunActor(NamedTuple):
    """One run's greedy actor: params as a nested dict of numpy arrays, and its sizes."""

    agent: str
    seed: int
    params: dict
    hidden: tuple
    obs_size: int
    action_size: int
    meta: dict


def _flatten(tree, prefix=()) -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict) or hasattr(value, "items"):
            out.update(_flatten(value, prefix + (str(key),)))
        else:
            out["/".join(prefix + (str(key),))] = np.asarray(value, np.float32)
    return out


def _unflatten(flat: dict) -> dict:
    tree: dict = {}
    for path, value in flat.items():
        node = tree
        *parents, leaf = path.split("/")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return tree


def write(out_dir: str, cfg, agents, seeds: int, actor_params, episodes_done: int, obs_size: int,
          action_size: int) -> str:
    """Write ``out_dir/actors.npz``. ``actor_params``: the actor pytree with a leading
    run axis (agents × seeds, agent-major), already on the host or not."""
    import jax

    from apfjax.io_utils import atomic_path

    host = jax.device_get(actor_params)
    flat = _flatten(host)
    arrays = {}
    for a, agent in enumerate(agents):
        for s in range(seeds):
            run = a * seeds + s
            for path, value in flat.items():
                arrays[f"{agent}/{s}/{path}"] = np.ascontiguousarray(value[run])
    env = cfg.env
    meta = {
        "format": FORMAT,
        "algorithm": cfg.agent.algorithm,
        "actor_hidden": list(cfg.agent.actor_hidden),
        "obs_size": int(obs_size),
        "action_size": int(action_size),
        "agents": list(agents),
        "seeds": int(seeds),
        "episodes_done": int(episodes_done),
        "env": {"step_mode": env.step_mode, "goal": env.goal, "observation": env.observation,
                "collision": env.collision, "max_steps": env.max_steps, "time_limit_quirk": env.time_limit_quirk,
                "collision_check": env.collision_check},
    }
    path = os.path.join(out_dir, FILE)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, meta=np.asarray(json.dumps(meta)), **arrays)
    return path


def write_from_state(out_dir: str, cfg, layout_agents, seeds: int, agent_state, first_run: int,
                     episodes_done: int, obs_size: int, action_size: int) -> str:
    """``write`` for runs [first_run, first_run + agents × seeds) of a batched agent state."""
    import jax

    n = len(layout_agents) * seeds
    actor = jax.tree.map(lambda x: x[first_run:first_run + n], agent_state.actor)
    return write(out_dir, cfg, layout_agents, seeds, actor, episodes_done, obs_size, action_size)


class PolicyFileError(ValueError):
    """No actors file, or no such agent / seed in it."""


def read_meta(run_dir: str) -> dict:
    path = os.path.join(run_dir, FILE)
    if not os.path.exists(path):
        raise PolicyFileError(f"{path} not found: train into this directory first (the runner writes {FILE} "
                              "at the end of training)")
    with np.load(path, allow_pickle=False) as npz:
        return json.loads(str(npz["meta"]))


def load(run_dir: str, agent: str | None = None, seed: int = 0) -> RunActor:
    """One run's actor from ``run_dir/actors.npz``; ``agent`` defaults to the last
    agent of the run (``apf_ddpg`` in the paper's experiment)."""
    meta = read_meta(run_dir)
    if meta["algorithm"] not in GREEDY_ALGORITHMS:
        raise PolicyFileError(f"{FILE} of a {meta['algorithm']!r} run: render and export take a deterministic "
                              f"actor; allowed agent.algorithm: {list(GREEDY_ALGORITHMS)}")
    agent = meta["agents"][-1] if agent is None else agent
    if agent not in meta["agents"]:
        raise PolicyFileError(f"--agent {agent!r} is not in {FILE}; allowed: {meta['agents']}")
    if not 0 <= seed < meta["seeds"]:
        raise PolicyFileError(f"--seed {seed} is out of range; allowed: 0..{meta['seeds'] - 1}")
    prefix = f"{agent}/{seed}/"
    with np.load(os.path.join(run_dir, FILE), allow_pickle=False) as npz:
        flat = {k[len(prefix):]: np.asarray(npz[k]) for k in npz.files if k.startswith(prefix)}
    return RunActor(agent, seed, _unflatten(flat), tuple(meta["actor_hidden"]), meta["obs_size"],
                    meta["action_size"], meta)


def layers(params: dict) -> list[np.ndarray]:
    """The actor's (padded_rows(in), out) weight matrices, input layer first."""
    mlp = params["params"]["MLP_0"]
    names = sorted(mlp, key=lambda n: int(n.rsplit("_", 1)[1]))
    return [np.asarray(mlp[n]["w"], np.float32) for n in names]


def numpy_act(weights: list[np.ndarray], obs: np.ndarray) -> np.ndarray:
    """Greedy action (..., A) in [-1, 1] for obs (..., O), in float32 numpy: per layer
    [x, 1] @ W[:in + 1], ReLU between layers, tanh at the end."""
    x = np.asarray(obs, np.float32)
    for i, w in enumerate(weights):
        n_in = x.shape[-1]
        x = np.concatenate([x, np.ones(x.shape[:-1] + (1,), np.float32)], axis=-1) @ w[: n_in + 1]
        if i < len(weights) - 1:
            x = np.maximum(x, 0.0)
    return np.tanh(x)
