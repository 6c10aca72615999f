"""Small pytree helpers shared by the agent, the APF and the training loop."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def select(cond, new, old):
    """Leafwise ``where(cond, new, old)``: the masked no-op used for runs and updates
    that must leave their state exactly as it was."""
    return jax.tree.map(lambda a, b: jnp.where(cond, a, b), new, old)
