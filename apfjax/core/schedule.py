"""What ``train.compaction`` means, in plain numbers: the sub-batch sizes a schedule
gives a batch of runs, and a host-side replay of the step loop that counts the run-steps
it computes (``compaction.step_until_done`` is the loop itself). numpy only, so the
runner's timings and ``analysis/work.py`` count the work without JAX.
"""

from __future__ import annotations

import math

import numpy as np


def sizes(n_runs: int, schedule: tuple) -> tuple:
    """Sub-batch sizes for ``schedule`` (``train.compaction``): ceil(f · n_runs) for a
    fraction f in (0, 1), k runs for an integer k >= 1; in order, keeping only those
    that shrink the batch (so a lone run never compacts). Python ints, static.

    Counts give the same sub-batch shapes whatever the number of runs, fractions the
    same share of it."""
    out, current = [], n_runs
    for f in schedule:
        size = int(f) if is_count(f) else math.ceil(f * n_runs)
        if size < current:
            out.append(size)
            current = size
    return tuple(out)


def is_count(entry) -> bool:
    """Whether a ``train.compaction`` entry is a run count (an int >= 1) rather than a fraction."""
    return isinstance(entry, (int, np.integer)) and not isinstance(entry, bool) and entry >= 1


def batch_sizes(lengths: np.ndarray, sub_sizes: tuple) -> np.ndarray:
    """Host-side replay of the loop: lengths (R, E) steps taken per run and episode ->
    (T, E) the batch size in use at each loop step t of each episode (R, or the smallest
    of ``sub_sizes`` that holds the live runs; 0 once the episode has ended)."""
    lengths = np.asarray(lengths)
    n, horizon = lengths.shape[0], int(lengths.max(initial=0))
    t = np.arange(horizon)[:, None, None]
    live = (lengths[None] > t).sum(axis=1)  # (T, E) live runs at the start of each step
    batch = np.full(live.shape, n)
    for size in sub_sizes:
        batch = np.where(live <= size, np.minimum(batch, size), batch)
    return np.where(live > 0, batch, 0)


def rows_stepped(lengths: np.ndarray, sub_sizes: tuple) -> np.ndarray:
    """Host-side account of the work: lengths (R, E) -> (E,) rows stepped per episode,
    the sum over the episode's loop steps of the batch size in use (``batch_sizes``)."""
    return batch_sizes(lengths, sub_sizes).sum(axis=0)
