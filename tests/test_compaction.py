"""Compaction (``core/compaction.py``, ``core/schedule.py``): the sub-batch sizes, the gather/scatter
round trip, and ``step_until_done`` against a plain while loop and a Python model of
which rows get computed at every step."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from apfjax.core import compaction, schedule


class Toy(NamedTuple):
    t: jax.Array
    active: jax.Array  # (R,)
    remaining: jax.Array  # (R,) steps left in the episode
    total: jax.Array  # (R,) sum of the t at which the run stepped
    computed: jax.Array  # (R,) steps at which the run sat in the batch, live or not


HORIZON = 12


def _toy_step(c: Toy) -> Toy:
    on = c.active.astype(jnp.int32)
    remaining = c.remaining - on
    return Toy(c.t + 1, c.active & (remaining > 0), remaining, c.total + on * c.t, c.computed + 1)


def _toy_live(c: Toy):
    return (c.t < HORIZON) & jnp.any(c.active)


def _toy(lengths) -> Toy:
    lengths = jnp.asarray(lengths, jnp.int32)
    zeros = jnp.zeros_like(lengths)
    return Toy(jnp.zeros((), jnp.int32), lengths > 0, lengths, zeros, zeros)


def _model(lengths, sub_sizes):
    """(per run, the steps it is computed in a batch and kept; rows stepped in all).
    The batch shrinks to the live runs plus finished padding rows (both in run order)
    whenever the live ones fit in the next size, and what the padding rows compute
    there is never written back."""
    lengths = list(lengths)
    batch, levels, computed, padding = list(range(len(lengths))), list(sub_sizes), [0] * len(lengths), set()
    rows = 0
    for t in range(HORIZON):
        live = [r for r in batch if lengths[r] > t]
        while levels and len(live) <= levels[0] and live:
            size = levels.pop(0)
            batch = (live + [r for r in batch if r not in live])[:size]
            padding |= set(batch) - set(live)
        if not live:
            break
        rows += len(batch)
        for r in batch:
            computed[r] += r not in padding
    return computed, rows


def test_sizes_keep_only_shrinking_levels():
    assert schedule.sizes(40, (0.5, 0.25)) == (20, 10)
    assert schedule.sizes(4, (0.5, 0.25)) == (2, 1)
    assert schedule.sizes(3, (0.5, 0.4)) == (2,)  # ceil(1.2) = 2 would not shrink
    assert schedule.sizes(1, (0.5,)) == ()
    assert schedule.sizes(40, ()) == ()


def test_live_rows_and_round_trip():
    active = jnp.array([False, True, False, True, True, False])
    rows = compaction.live_rows(active, 4)
    np.testing.assert_array_equal(rows, [1, 3, 4, 0])
    c = _toy([0, 3, 0, 2, 5, 0])
    sub = compaction.take_runs(c, rows)
    np.testing.assert_array_equal(sub.remaining, [3, 2, 5, 0])
    sub = sub._replace(t=sub.t + 7, remaining=sub.remaining * 10)
    back = compaction.put_runs(c, rows, c.active[rows], sub)
    # the padding row (run 0) is not written back
    np.testing.assert_array_equal(back.remaining, [0, 30, 0, 20, 50, 0])
    assert int(back.t) == 7


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("fractions", [(0.5,), (0.5, 0.25), (0.75, 0.5, 0.2)])
def test_step_until_done_equals_the_plain_loop_and_skips_finished_runs(seed, fractions):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(0, HORIZON + 4, size=10)  # some end at once, some hit the horizon
    sub_sizes = schedule.sizes(10, fractions)
    plain = jax.jit(lambda c: jax.lax.while_loop(_toy_live, _toy_step, c))(_toy(lengths))
    compact = jax.jit(lambda c: compaction.step_until_done(c, _toy_step, _toy_live, sub_sizes))(_toy(lengths))
    for name in ("t", "active", "remaining", "total"):
        np.testing.assert_array_equal(getattr(compact, name), getattr(plain, name), err_msg=name)
    np.testing.assert_array_equal(compact.computed, _model(lengths, sub_sizes)[0])
    assert compact.computed.sum() <= plain.computed.sum()


def test_rows_stepped_counts_the_batch_in_use():
    rng = np.random.default_rng(5)
    lengths = rng.integers(0, HORIZON + 1, size=(10, 6))  # at most the horizon, as in training
    lengths[:, 0] = 0  # an episode with no step
    for fractions in [(), (0.5,), (0.5, 0.25)]:
        sub_sizes = schedule.sizes(10, fractions)
        want = [_model(lengths[:, e], sub_sizes)[1] for e in range(6)]
        np.testing.assert_array_equal(schedule.rows_stepped(lengths, sub_sizes), want)
    np.testing.assert_array_equal(schedule.rows_stepped(lengths, ()), 10 * lengths.max(axis=0))
