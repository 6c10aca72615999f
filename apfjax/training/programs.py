"""The training programs of this process, built once per static part of a config.

``make_train`` and its jitted init and chunk are cached by ``config.program_key`` (and
the chunk by its episode count and devices), so repeated runs of one config (a
resume, a sweep's batches, the actors of a checkpoint, tests) trace and compile once.
"""

from __future__ import annotations

import jax

from apfjax import config
from apfjax.training import parallel
from apfjax.training.experiment import make_layout, run_inputs
from apfjax.training.train import Train, make_train

_TRAINS: dict = {}
_JITTED: dict = {}


def program(cfg: config.Config) -> Train:
    """``make_train(cfg)`` (its env and agent too), built once per static part of ``cfg``."""
    key = config.program_key(cfg)
    if key not in _TRAINS:
        _TRAINS[key] = make_train(cfg)
    return _TRAINS[key]


def jitted(cfg: config.Config, n_episodes: int, mesh):
    """Jitted (init, chunk of ``n_episodes``) for the static part of ``cfg`` on ``mesh``
    (None: one device)."""
    key = (config.program_key(cfg), n_episodes, None if mesh is None else tuple(d.id for d in mesh.devices.flat))
    if key not in _JITTED:
        train = program(cfg)
        _JITTED[key] = (parallel.jit_init(train.init), parallel.jit_chunk(train.run_chunk, n_episodes, mesh))
    return _JITTED[key]


def state_like(cfg: config.Config, n_runs: int):
    """ShapeDtypeStructs of the train state of ``n_runs`` runs of ``cfg`` (traces init
    only), what a checkpoint of them is restored into."""
    layout = make_layout([cfg.replace(**{"train.seeds": n_runs // len(cfg.agents)})])
    init_fn, _ = jitted(cfg, cfg.train.chunk_episodes, None)
    return jax.eval_shape(init_fn, *run_inputs(layout))
