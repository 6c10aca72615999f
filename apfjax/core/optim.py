"""The one optimiser factory: Adam in optax's form or in Keras's form, with the
learning rate held in the optimiser state so that it can differ per run.

optax (Kingma & Ba, Algorithm 1, eps = 1e-8)::

    θ -= lr · m̂ / (√v̂ + ε),           m̂ = m / (1 − β1^t), v̂ = v / (1 − β2^t)

Keras (``keras.optimizers.Adam``, eps = 1e-7; the "ε̂" form of the same paper's
§2, with ε added to √v before the bias correction)::

    lr_t = lr · √(1 − β2^t) / (1 − β1^t)
    θ -= lr_t · m / (√v + ε)

The two differ by ε_optax = ε / √(1 − β2^t), a step-dependent ε no optax transform
takes, hence ``keras_adam``.

Layouts of the moments (``train.adam_layout``): ``leaves`` keeps them as trees like
the parameters, so XLA updates each leaf on its own; ``flat`` keeps one vector per
network (``jax.flatten_util.ravel_pytree`` order) and computes Adam and the Polyak
update in one elementwise pass over it. The formulas are the same; XLA:CPU vectorises
a leaf and the same numbers inside a longer vector differently (which elements take
the vector loop, which the scalar tail, with or without a fused multiply-add), so on
the CPU an update can differ in the last bit or two (``tests/test_perf.py``), and RL
then amplifies that as it does any rounding.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

ADAM_FORMS = ("optax", "keras")
LAYOUTS = ("leaves", "flat")


class KerasAdamState(NamedTuple):
    count: jax.Array  # () int32, steps taken
    mu: optax.Updates  # first moment m, like the params
    nu: optax.Updates  # second moment v, like the params


def keras_adam(learning_rate, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-7) -> optax.GradientTransformation:
    """Adam exactly as Keras computes it, in Keras's order of operations:
    m += (g − m)(1 − β1); v += (g² − v)(1 − β2); update = −(m · lr_t) / (√v + ε)."""

    def init_fn(params):
        return KerasAdamState(
            jnp.zeros((), jnp.int32), jax.tree.map(jnp.zeros_like, params), jax.tree.map(jnp.zeros_like, params)
        )

    def update_fn(updates, state, params=None):
        del params
        count = optax.safe_int32_increment(state.count)
        mu = jax.tree.map(lambda m, g: m + (g - m) * (1.0 - b1), state.mu, updates)
        nu = jax.tree.map(lambda v, g: v + (g * g - v) * (1.0 - b2), state.nu, updates)
        t = count.astype(jnp.float32)
        lr_t = learning_rate * jnp.sqrt(1.0 - b2**t) / (1.0 - b1**t)
        out = jax.tree.map(lambda m, v: -(m * lr_t) / (jnp.sqrt(v) + eps), mu, nu)
        return out, KerasAdamState(count, mu, nu)

    return optax.GradientTransformation(init_fn, update_fn)


def flat(tx: optax.GradientTransformation) -> optax.GradientTransformation:
    """``tx`` on the parameters raveled into one vector: its state holds (P,) moments
    for P parameters, and an update is one elementwise pass over them; the updates
    come back as a tree like the parameters."""

    def init_fn(params):
        return tx.init(ravel_pytree(params)[0])

    def update_fn(updates, state, params=None):
        grads, unravel = ravel_pytree(updates)
        out, state = tx.update(grads, state, None if params is None else ravel_pytree(params)[0])
        return unravel(out), state

    return optax.GradientTransformation(init_fn, update_fn)


def make_optimizer(form: str = "optax", layout: str = "leaves") -> optax.GradientTransformation:
    """Adam in ``form`` ("optax": ``optax.adam`` defaults; "keras": ``keras_adam``)
    whose learning rate is ``opt_state.hyperparams["learning_rate"]`` (set it per run
    after ``init``), with its moments laid out as ``layout`` (see the module docstring)."""
    if layout not in LAYOUTS:
        raise ValueError(f"adam_layout={layout!r}; allowed values: {list(LAYOUTS)}")
    if form == "optax":
        tx = optax.inject_hyperparams(optax.adam)(learning_rate=1e-3)
    elif form == "keras":
        tx = optax.inject_hyperparams(keras_adam)(learning_rate=1e-3)
    else:
        raise ValueError(f"adam={form!r}; allowed values: {list(ADAM_FORMS)}")
    return flat(tx) if layout == "flat" else tx


def polyak(new, old, tau, layout: str = "leaves"):
    """Targets tracking ``new`` at rate ``tau``: τ·new + (1 − τ)·old
    (``optax.incremental_update``), leaf by leaf or, with ``layout="flat"``, in one
    pass over the raveled trees."""
    if layout == "flat":
        new_flat, unravel = ravel_pytree(new)
        return unravel(optax.incremental_update(new_flat, ravel_pytree(old)[0], tau))
    return optax.incremental_update(new, old, tau)


def init_with_lr(tx: optax.GradientTransformation, params, lr) -> optax.OptState:
    """``tx.init(params)`` with the run's learning rate ``lr`` () in its state."""
    state = tx.init(params)
    state.hyperparams["learning_rate"] = jnp.asarray(lr, jnp.float32)
    return state
