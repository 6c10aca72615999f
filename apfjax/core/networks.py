"""Actor, critic and potential networks (flax.linen MLPs).

Layers use Glorot-uniform kernels and zero biases, the Keras defaults of the
authors' TensorFlow code. Each affine layer keeps its bias as the last row of one
(in + 1, out) matrix and multiplies [x, 1] by it: the bias gradient then comes out
of the same matmul as the kernel's. A separate bias would get its gradient from a
reduction over the batch, and XLA picks a reduction's summation order by the shape
of the whole vmapped batch, so a run's numbers would change (in the last bit, then
chaotically) with the number of runs batched or sharded beside it.

The matrix also carries zero rows up to a multiple of 8 (513 -> 520): GPU tensor-core
GEMMs need 16-byte-aligned rows, and with K = 513 cuBLAS falls back to its unaligned
kernels. The GPU multiplies [x, 1, 0, ...] by the whole matrix; the CPU multiplies
[x, 1] by its first in + 1 rows, because XLA:CPU sums a K = 520 product in another
order than a K = 513 one and rounds a lone run differently from a batched one at that
size. The zero rows get zero gradients, so Adam keeps them exactly zero.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

_glorot = nn.initializers.glorot_uniform()


ROW_MULTIPLE = 8


def padded_rows(n_in: int) -> int:
    """Rows of an Affine weight matrix for ``n_in`` inputs: in + 1, rounded up to 8."""
    return -(-(n_in + 1) // ROW_MULTIPLE) * ROW_MULTIPLE


def _affine_init(key, shape, n_in: int, dtype=jnp.float32):
    """Glorot-uniform over the (in, out) kernel rows, zeros in the bias and pad rows."""
    kernel = _glorot(key, (n_in, shape[1]), dtype)
    return jnp.concatenate([kernel, jnp.zeros((shape[0] - n_in, shape[1]), dtype)])


def _padded_product() -> bool:
    """Multiply by the zero rows too (GPU), or slice them off first (CPU); see above."""
    return jax.default_backend() != "cpu"


class Affine(nn.Module):
    """x (..., in) -> [x, 1] @ W[:in + 1], with W (padded_rows(in), out) =
    [kernel; bias; zeros]."""

    features: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        n_in = x.shape[-1]
        rows = padded_rows(n_in)
        w = self.param("w", lambda key, shape: _affine_init(key, shape, n_in), (rows, self.features))
        ones = jnp.ones(x.shape[:-1] + (1,), x.dtype)
        if not _padded_product():
            return jnp.concatenate([x, ones], axis=-1) @ w[: n_in + 1]
        zeros = jnp.zeros(x.shape[:-1] + (rows - n_in - 1,), x.dtype)
        return jnp.concatenate([x, ones, zeros], axis=-1) @ w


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
