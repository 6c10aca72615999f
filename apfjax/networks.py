"""Actor, critic and potential networks (flax.linen MLPs).

Dense layers use Glorot-uniform kernels and zero biases, the Keras defaults of the
authors' TensorFlow code.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

_init = nn.initializers.glorot_uniform()


class MLP(nn.Module):
    """ReLU MLP: hidden widths, then a linear layer of ``out`` units."""

    hidden: Sequence[int]
    out: int

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width, kernel_init=_init)(x))
        return nn.Dense(self.out, kernel_init=_init)(x)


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
