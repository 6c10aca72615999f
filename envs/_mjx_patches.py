"""One GPU speed patch to MJX's maths, installed when ``envs`` imports ``mujoco.mjx``.

``mujoco.mjx._src.math.axis_angle_to_quat`` builds the quaternion with ``jnp.insert``,
which JAX lowers to an argsort, three scatters and two scatter-adds. Kinematics calls
it once per hinge joint, so one step of the 7-joint arm carries 7 sorts and 35
scatters. Under ``--xla_gpu_deterministic_ops`` XLA rewrites every one of those
scatters into a sort-based kernel sequence (they are not marked unique), which cost
about 90 µs of the 1.17 ms RL step on an H100 (``benchmarks/bench_train.py --profile``).

The replacement concatenates the same two pieces, so the quaternion is bitwise the
same. XLA then fuses the kinematics around it differently, so body positions can
move in the last bit (<= 2e-7 m; ``tests/test_env.py`` checks both). It applies on
GPUs only (see ``axis_angle_to_quat``). MJX calls the function through its module
attribute, so patching the attribute changes every caller.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_ORIGINAL = {}


def axis_angle_to_quat(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """Quaternion (4,) (w, x, y, z) of a rotation by ``angle`` (rad) about unit ``axis`` (3,).

    On the CPU this is MJX's own function: there the scatters cost nothing extra, and
    XLA:CPU compiles the concatenated form of the kinematics a little differently for a
    lone run than for a batch of runs, which would break the bitwise equality of sharded
    and single-device runs that ``tests/test_training.py`` checks."""
    if jax.default_backend() == "cpu":
        return _ORIGINAL["axis_angle_to_quat"](axis, angle)
    return concat_axis_angle_to_quat(axis, angle)


def concat_axis_angle_to_quat(axis: jax.Array, angle: jax.Array) -> jax.Array:
    """The patched computation itself, on any backend."""
    s, c = jnp.sin(angle * 0.5), jnp.cos(angle * 0.5)
    return jnp.concatenate([jnp.reshape(c, (1,)), axis * s])


def install() -> None:
    """Swap in the patched function (idempotent)."""
    from mujoco.mjx._src import math as mjx_math

    if "axis_angle_to_quat" not in _ORIGINAL:
        _ORIGINAL["axis_angle_to_quat"] = mjx_math.axis_angle_to_quat
    mjx_math.axis_angle_to_quat = axis_angle_to_quat


def original_axis_angle_to_quat():
    """MJX's unpatched function."""
    from mujoco.mjx._src import math as mjx_math

    return _ORIGINAL.get("axis_angle_to_quat", mjx_math.axis_angle_to_quat)
