"""Spread the run axis over devices with jax.sharding (a 1-D ``Mesh`` + ``NamedSharding``).

The train state is one global ``jax.Array`` pytree sharded on its run axis, so orbax
saves and restores it as such. Runs never talk to each other, so each device runs
the *single-device* program on its own shard: JAX dispatches the D calls
asynchronously and they overlap; there are no collectives in the step loop, and
each device's while-loop stops as soon as its own episodes end.

Why not ``shard_map`` or ``pmap``: XLA compiles a multi-device executable with other
fusion choices than a single-device one (seen on the CPU in optax's Adam update:
last-bit differences that RL then amplifies), so a seed's numbers would depend on
the device count. One single-device executable per shard, whose per-run numbers do
not depend on the batch size (see ``networks.Affine``), keeps them identical.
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


def jit_init(init):
    """jit(init) for the default backend. On a CPU its LLVM optimisation is off:
    init runs once, and at the default level XLA:CPU spends 10-20 s optimising its
    unrolled random-number code. The numbers are bitwise the same: the pure
    ``train.train``, whose init is optimised inside one program, matches the runner's
    first episodes exactly (``tests/test_training.py``)."""
    if jax.default_backend() == "cpu":
        return jax.jit(init, compiler_options={"xla_backend_optimization_level": 0})
    return jax.jit(init)


def jit_chunk(run_chunk, n_episodes: int, mesh: Mesh | None):
    """jit(run_chunk) for a fixed number of episodes, over ``mesh``'s devices if given.

    Input: run-batched state (R, ...), sharded by ``put``. Output, dispatched
    asynchronously: (state sharded the same way, metrics for ``fetch_metrics``).
    The input is not donated, so the caller can checkpoint it while the next chunk
    runs."""
    fn = jax.jit(functools.partial(run_chunk, n_episodes=n_episodes))
    if mesh is None:
        return fn

    def call(state):
        treedef = jax.tree.structure(state)
        outs = [fn(shard) for shard in device_shards(state, mesh)]
        per_device = [jax.tree.leaves(state_d) for state_d, _ in outs]
        new_leaves = [_assemble(list(pieces), mesh) for pieces in zip(*per_device)]
        return jax.tree.unflatten(treedef, new_leaves), _PerDevice(tuple(o[1] for o in outs))

    return call


def device_shards(tree, mesh: Mesh | None) -> list:
    """A run-sharded pytree as one pytree per device (its runs, in mesh order), for a
    single-device program to run on each as ``jit_chunk`` does; ``[tree]`` without a mesh."""
    if mesh is None:
        return [tree]
    leaves, treedef = jax.tree.flatten(tree)
    shards = [_device_shards(x, mesh) for x in leaves]
    return [jax.tree.unflatten(treedef, [s[d] for s in shards]) for d in range(n_devices(mesh))]


class _PerDevice(tuple):
    """Metrics of a sharded chunk, one (n_episodes, R_d) pytree per device, not yet fetched."""


def fetch_metrics(metrics):
    """Wait for a chunk's metrics and return them on the host as numpy, (n_episodes, R)."""
    if isinstance(metrics, _PerDevice):
        parts = jax.device_get(list(metrics))
        return jax.tree.map(lambda *m: np.concatenate(m, axis=1), *parts)
    return jax.tree.map(np.asarray, jax.device_get(metrics))


def _device_shards(x: jax.Array, mesh: Mesh) -> list:
    """The per-device pieces of a run-sharded array, in mesh order."""
    by_device = {s.device: s.data for s in x.addressable_shards}
    return [by_device[d] for d in mesh.devices.flat]


def _assemble(pieces: list, mesh: Mesh) -> jax.Array:
    """Per-device pieces (in mesh order) -> one global array sharded on axis 0."""
    shape = (sum(p.shape[0] for p in pieces),) + pieces[0].shape[1:]
    return jax.make_array_from_single_device_arrays(shape, NamedSharding(mesh, P(AXIS)), pieces)
