"""The final greedy actor of every run, kept small: ``actors.npz`` in the run directory.

A run directory's checkpoints hold the whole train state (replay buffers, critics,
optimiser moments, APF queues); the greedy actors alone are what ``render`` and
``export`` need, so the runner also writes them here at the end of training. Each is
in the one form the agent contract gives (``agents.base.GreedyActor``): the params of
``networks.Actor(actor_hidden, action_size)``, whose tanh output is the agent's
greedy action.

Layout of ``actors.npz`` (numpy only, ``allow_pickle=False``):

  meta                      JSON string: format, algorithm, greedy (false: the agent
                            has no greedy actor and the file holds no arrays),
                            actor_hidden, obs_size, action_size, agents, seeds (how
                            many), seed_ids (their ids, ``apfjax.seeds``),
                            episodes_done, env (the run's ``EnvOptions``, every field)
  <agent>/<seed id>/<path>  float32 array of one actor parameter, ``path`` being its
                            flax tree path, e.g. ``params/MLP_0/Affine_0/w``

Each ``w`` is an (padded_rows(in), out) matrix [kernel; bias; zero rows] (see
``networks.Affine``); the greedy action is tanh of the MLP's output. Files of formats
1 and 2 name a seed by its position 0, 1, ... instead of its id and have no
``seed_ids``: their ids are read from the run's config.yaml (``train.seed`` onwards;
0 onwards without one). Format 1 files (no ``greedy`` key, ``env`` without the fields
added since) read the same way when their last layer has ``action_size`` outputs;
others are refused in one line. A file may hold some seeds only (``kept_seeds``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import NamedTuple

import numpy as np

from apfjax import run_files

FILE = run_files.ACTORS
FORMAT = 3
READS = (1, 2, 3)  # the formats ``load`` reads
BY_POSITION = (1, 2)  # formats whose keys name a seed by its position, not its id


class RunActor(NamedTuple):
    """One run's greedy actor: params as a nested dict of numpy arrays, and its sizes;
    ``seed`` is its seed id."""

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


def write(out_dir: str, cfg, agents, seeds: int, actor_params, hidden, episodes_done: int, obs_size: int,
          action_size: int) -> str:
    """Write ``out_dir/actors.npz``. ``actor_params``: the greedy actors' params
    (``networks.Actor(hidden, action_size)``) with a leading run axis (agents × seeds,
    agent-major), on the host or not; None for an agent without a greedy actor."""
    import jax

    from apfjax.io_utils import atomic_path

    from apfjax.seeds import of_config

    ids = of_config(cfg)
    arrays = {}
    if actor_params is not None:
        flat = _flatten(jax.device_get(actor_params))
        for a, agent in enumerate(agents):
            for s in range(seeds):
                run = a * seeds + s
                for path, value in flat.items():
                    arrays[f"{agent}/{ids[s]}/{path}"] = np.ascontiguousarray(value[run])
    meta = {
        "format": FORMAT,
        "algorithm": cfg.agent.algorithm,
        "greedy": actor_params is not None,
        "actor_hidden": list(hidden),
        "obs_size": int(obs_size),
        "action_size": int(action_size),
        "agents": list(agents),
        "seeds": int(seeds),
        "seed_ids": ids,
        "episodes_done": int(episodes_done),
        "env": dataclasses.asdict(cfg.env),
    }
    path = run_files.actors_path(out_dir)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, meta=np.asarray(json.dumps(meta)), **arrays)
    return path


def write_from_state(out_dir: str, cfg, layout_agents, seeds: int, agent, agent_state, first_run: int,
                     episodes_done: int, obs_size: int, action_size: int) -> str:
    """``write`` for runs [first_run, first_run + agents × seeds) of a batched agent
    state, through ``agent.greedy`` (an ``agents.Agent``)."""
    import jax

    n = len(layout_agents) * seeds
    greedy, params, hidden = agent.greedy, None, ()
    if greedy is not None:
        runs = jax.tree.map(lambda x: x[first_run:first_run + n], agent_state)
        params, hidden = jax.vmap(greedy.params)(runs), greedy.hidden
    return write(out_dir, cfg, layout_agents, seeds, params, hidden, episodes_done, obs_size, action_size)


def env_options(meta: dict):
    """The ``envs.options.EnvOptions`` of an actors file's run (fields a format 1 file
    lacks take their defaults)."""
    from envs.options import EnvOptions

    names = {f.name for f in dataclasses.fields(EnvOptions)}
    return EnvOptions(**{k: v for k, v in meta["env"].items() if k in names})


class PolicyFileError(ValueError):
    """No actors file, or no such agent / seed in it."""


def read_meta(run_dir: str) -> dict:
    """The actors file's meta, with ``seed_ids`` filled in for a file of format 1 or 2
    (see the module doc)."""
    path = run_files.actors_path(run_dir)
    if not os.path.exists(path):
        raise PolicyFileError(f"{path} not found: train into this directory first (the runner writes {FILE} "
                              "at the end of training)")
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
    if "seed_ids" not in meta and isinstance(meta.get("seeds"), int):
        first = _first_seed_id(run_dir)
        meta["seed_ids"] = list(range(first, first + meta["seeds"]))
    return meta


def _key(meta: dict, seed_id: int) -> str:
    """How the file names seed ``seed_id`` in its keys (its id; its position in formats 1, 2)."""
    return str(meta["seed_ids"].index(seed_id) if meta["format"] in BY_POSITION else seed_id)


def kept_ids(meta: dict, agent: str) -> list[int]:
    """The seed ids of ``agent`` that the file holds: all of ``seed_ids``, or those its
    ``kept_seeds`` names (a pruned file; positions in formats 1 and 2)."""
    kept = meta.get("kept_seeds")
    if not isinstance(kept, dict) or agent not in kept:
        return list(meta["seed_ids"])
    if meta["format"] in BY_POSITION:
        return [meta["seed_ids"][k] for k in kept[agent]]
    return [int(k) for k in kept[agent]]


def prune(src: str, dest: str, keep: dict) -> dict:
    """Write to ``dest`` the actors file ``src`` (format 3) with only the seed ids
    ``keep[agent]`` of each agent, recorded as ``kept_seeds``. Returns the meta written."""
    from apfjax.io_utils import atomic_path

    with np.load(src, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta"]))
        if meta.get("format") != FORMAT:
            raise PolicyFileError(f"{src} has format {meta.get('format')!r}; prune reads format {FORMAT}")
        prefixes = tuple(f"{a}/{int(s)}/" for a, ids in keep.items() for s in ids)
        arrays = {k: npz[k] for k in npz.files if k.startswith(prefixes)}
    meta["kept_seeds"] = {a: sorted({int(s) for s in ids}) for a, ids in keep.items()}
    with atomic_path(dest) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, meta=np.asarray(json.dumps(meta)), **arrays)
    return meta


def _first_seed_id(run_dir: str) -> int:
    """``train.seed`` of the run's config.yaml (0 without one)."""
    from apfjax.seeds import of_raw_config

    ids = of_raw_config(run_files.read_config_mapping(run_dir, required=False))
    return ids[0] if ids else 0


def pick(meta: dict, agent: str | None = None, seed: int | None = None) -> tuple[str, int]:
    """The (agent, seed id) that ``load`` reads from an actors file with ``meta``:
    ``agent`` (default: the last agent of the run), seed id ``seed`` (default: the
    first that the file holds of that agent). Raises ``PolicyFileError`` for an agent
    or a seed id that the file does not hold."""
    from apfjax.errors import UserError
    from apfjax.seeds import index

    agent = meta["agents"][-1] if agent is None else agent
    if agent not in meta["agents"]:
        raise PolicyFileError(f"--agent {agent!r} is not in {FILE}; allowed: {meta['agents']}")
    ids = kept_ids(meta, agent)
    seed = ids[0] if seed is None else int(seed)
    try:
        index(ids, seed)
    except UserError as err:
        kept = " (the seeds this file keeps)" if ids != meta["seed_ids"] else ""
        raise PolicyFileError(f"{err}{kept}") from None
    return agent, seed


def load(run_dir: str, agent: str | None = None, seed: int | None = None) -> RunActor:
    """One run's actor from ``run_dir/actors.npz``: agent ``agent`` (default: the last
    agent of the run, ``apf_ddpg`` in the paper's experiment), seed id ``seed``
    (default: the run's first; see ``pick``)."""
    meta = read_meta(run_dir)
    if meta.get("format") not in READS:
        raise PolicyFileError(f"{FILE} in {run_dir} has format {meta.get('format')!r}; allowed: {list(READS)}")
    if not meta.get("greedy", True):
        raise PolicyFileError(f"{FILE} of a {meta['algorithm']!r} run holds no actor: that agent has no greedy "
                              "actor (Agent.greedy is None), which render and export need")
    agent, seed = pick(meta, agent, seed)
    prefix = f"{agent}/{_key(meta, seed)}/"
    with np.load(run_files.actors_path(run_dir), allow_pickle=False) as npz:
        flat = {k[len(prefix):]: np.asarray(npz[k]) for k in npz.files if k.startswith(prefix)}
    if not flat:
        raise PolicyFileError(f"{FILE} in {run_dir} holds no actor of {agent!r} seed {seed}")
    params = _unflatten(flat)
    outputs = layers(params)[-1].shape[1]
    if outputs != meta["action_size"]:  # a format 1 file of an actor that is not in the greedy form
        raise PolicyFileError(f"{FILE} of a {meta['algorithm']!r} run (format {meta['format']}): its actor has "
                              f"{outputs} outputs; allowed: a greedy actor with {meta['action_size']} (format "
                              f"{FORMAT} files hold one for every agent that has it)")
    return RunActor(agent, seed, params, tuple(meta["actor_hidden"]), meta["obs_size"],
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
