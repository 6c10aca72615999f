"""Spread the run axis over devices with jax.sharding (a 1-D ``Mesh`` + ``shard_map``).

Runs never talk to each other, so each device runs the single-device program on its
slice of runs (``shard_map``): no collectives in the step loop, and each device's
while-loop stops as soon as its own episodes end. With one device nothing changes.
"""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

AXIS = "runs"


def make_mesh(n_devices: int | None = None) -> Mesh | None:
    """A mesh over the first ``n_devices`` devices (all by default); None for one."""
    devices = jax.devices()
    if n_devices is not None:
        if not 1 <= n_devices <= len(devices):
            raise ValueError(f"devices={n_devices} is not allowed; allowed: 1..{len(devices)} ({jax.default_backend()})")
        devices = devices[:n_devices]
    return None if len(devices) == 1 else Mesh(np.asarray(devices), (AXIS,))


def n_devices(mesh: Mesh | None) -> int:
    return 1 if mesh is None else mesh.devices.size


def padded_size(n_runs: int, mesh: Mesh | None) -> int:
    """Smallest multiple of the device count that holds ``n_runs``."""
    d = n_devices(mesh)
    return -(-n_runs // d) * d


def pad_runs(tree, n_padded: int):
    """Repeat the last run until the leading axis has ``n_padded`` entries. Padded
    runs compute like any other; their results are dropped by the caller."""
    def pad(x):
        extra = n_padded - x.shape[0]
        return x if extra == 0 else jax.numpy.concatenate([x, jax.numpy.repeat(x[-1:], extra, axis=0)])
    return jax.tree.map(pad, tree)


def put(tree, mesh: Mesh | None):
    """Place a run-batched pytree: sharded on its leading axis, or as is."""
    if mesh is None:
        return tree
    return jax.device_put(tree, NamedSharding(mesh, P(AXIS)))


def jit_chunk(run_chunk, n_episodes: int, mesh: Mesh | None):
    """jit(run_chunk) for a fixed number of episodes, sharded over ``mesh`` if given.

    Input: run-batched state (R, ...). Output: (state, metrics (n_episodes, R))."""
    fn = functools.partial(run_chunk, n_episodes=n_episodes)
    if mesh is not None:
        fn = jax.shard_map(fn, mesh=mesh, in_specs=P(AXIS), out_specs=(P(AXIS), P(None, AXIS)), check_vma=False)
    return jax.jit(fn, donate_argnums=0)
