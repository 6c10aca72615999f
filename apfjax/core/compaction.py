"""Stepping a batch of runs until their episodes end, on ever smaller sub-batches.

Late in training most runs reach the goal within a few steps while a few failing
ones keep the episode loop alive for the whole time limit. A finished run that stays
in the batch is masked, and a masked run costs as much as a live one. So once the
live runs fit in a smaller batch, they are gathered into one, stepped there, and
scattered back when their episodes end (``train.compaction`` gives the sizes as
fractions of the batch or as run counts; ``schedule.sizes`` turns it into sizes, and
``schedule.rows_stepped`` counts the work on the host).

The carry is any NamedTuple with a shared step counter ``t`` (a scalar), a per-run
``active`` flag (R,) and only per-run leaves (R, ...) otherwise. The step function
must leave a run with ``active`` false unchanged in everything that is kept, which
is what makes stepping a run in another batch, or not at all, give the same values.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

LOOP_SCOPE = "step_loop"  # names the step loops in the compiled program (benchmarks/lib/hlo_stats.py)


def live_rows(active: jax.Array, size: int) -> jax.Array:
    """(size,) row indices: the live runs first, in run order, then finished runs as
    padding. Needs sum(active) <= size."""
    return jnp.argsort(jnp.logical_not(active), stable=True)[:size]


def take_runs(carry, rows: jax.Array):
    """The carry restricted to ``rows`` (every leaf but the shared counter ``t``)."""
    return jax.tree.map(lambda x: x[rows], carry._replace(t=None))._replace(t=carry.t)


def put_runs(carry, rows: jax.Array, keep: jax.Array, sub):
    """Write the rows of ``sub`` marked by ``keep`` back into ``carry``; ``t`` comes
    from ``sub``. The kept rows come first and in order (``live_rows``), so the
    targets are sorted and unique: a plain scatter even under deterministic GPU ops."""
    n = carry.active.shape[0]
    target = jnp.where(keep, rows, n + jnp.arange(rows.shape[0]))

    def put(x, y):
        return x.at[target].set(y, mode="drop", indices_are_sorted=True, unique_indices=True)

    merged = jax.tree.map(put, carry._replace(t=None), sub._replace(t=None))
    return merged._replace(t=sub.t)


def step_until_done(carry, step: Callable, live: Callable, sub_sizes: tuple):
    """``lax.while_loop(live, step, carry)``, where each time the live runs fit in the
    next of ``sub_sizes`` (decreasing) the loop goes on with a gathered sub-batch.

    carry: (R, ...) per run, see the module docstring. step, live: as for
    ``lax.while_loop``, and valid for any batch size. Returns the carry as the plain
    while loop would, up to the rounding of a run stepped in a smaller batch."""
    if not sub_sizes:
        # the bare condition: extra terms in it change how XLA:CPU fuses the body,
        # and with that the last bit of a run's numbers
        with jax.named_scope(LOOP_SCOPE):
            return jax.lax.while_loop(live, step, carry)
    fits = sub_sizes[0]
    with jax.named_scope(LOOP_SCOPE):
        carry = jax.lax.while_loop(lambda c: live(c) & (jnp.sum(c.active) > fits), step, carry)

    def compact(c):
        rows = live_rows(c.active, fits)
        keep = c.active[rows]
        sub = step_until_done(take_runs(c, rows), step, live, sub_sizes[1:])
        return put_runs(c, rows, keep, sub)

    return jax.lax.cond(live(carry), compact, lambda c: c, carry)
