"""Actor, critic and potential networks (flax.linen MLPs).

Layers use Glorot-uniform kernels and zero biases, the Keras defaults of the
authors' TensorFlow code. Each affine layer keeps its bias as the last row of one
(in + 1, out) matrix and multiplies [x, 1] by it: the bias gradient then comes out
of the same matmul as the kernel's. A separate bias would get its gradient from a
reduction over the batch, and XLA picks a reduction's summation order by the shape
of the whole vmapped batch, so a run's numbers would change (in the last bit, then
chaotically) with the number of runs batched or sharded beside it.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

_glorot = nn.initializers.glorot_uniform()


def _affine_init(key, shape, dtype=jnp.float32):
    """Glorot-uniform over the (in, out) kernel rows, zeros in the bias row."""
    kernel = _glorot(key, (shape[0] - 1, shape[1]), dtype)
    return jnp.concatenate([kernel, jnp.zeros((1, shape[1]), dtype)])


class Affine(nn.Module):
    """x (..., in) -> [x, 1] @ W, with W (in + 1, out) = [kernel; bias]."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        w = self.param("w", _affine_init, (x.shape[-1] + 1, self.features))
        ones = jnp.ones(x.shape[:-1] + (1,), x.dtype)
        return jnp.concatenate([x, ones], axis=-1) @ w


class MLP(nn.Module):
    """ReLU MLP: hidden widths, then a linear layer of ``out`` units."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(Affine(width)(x))
        return Affine(self.out)(x)


class Actor(nn.Module):
    """obs (..., O) -> action (..., A) in [-1, 1] (tanh)."""

    hidden: Sequence[int]
    action_size: int

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP(self.hidden, self.action_size)(obs))


class Critic(nn.Module):
    """(obs (..., O), action (..., A)) -> Q (...,)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        return MLP(self.hidden, 1)(jnp.concatenate([obs, action], axis=-1))[..., 0]


class Potential(nn.Module):
    """Potential Φ: potential state (..., Z) in metres -> (...,)."""

    hidden: Sequence[int]

    @nn.compact
    def __call__(self, z: jax.Array) -> jax.Array:
        return MLP(self.hidden, 1)(z)[..., 0]
