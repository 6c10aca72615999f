"""How much stepping ``train.compaction`` would save on a finished run's episodes.

    python -m apfjax.analysis.work RUN_DIR [RUN_DIR ...] [--fractions 0.5,0.25 ...]

Reads the episode lengths in ``metrics.npz`` and, per list of fractions, gives the
run-steps computed (``compaction.rows_stepped``: a masked run in the batch counts)
relative to no compaction, next to the run-steps actually taken (the floor). This
counts work, not time: what a run-step costs at a smaller batch is for a benchmark
on the device to say. The lengths are those of the run as it ran; a run trained with
other compaction rounds differently and its trajectories differ.

Unlike the rest of apfjax.analysis this module imports jax, through apfjax.compaction,
whose schedule it replays.
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

from apfjax import io_utils

__all__ = ["DEFAULT_FRACTIONS", "compaction_work", "run_work", "main"]

DEFAULT_FRACTIONS = ((0.5,), (0.5, 0.25), (0.5, 0.25, 0.125), (0.75, 0.5, 0.25))


def compaction_work(lengths, fraction_lists: Sequence[tuple] = DEFAULT_FRACTIONS) -> dict:
    """lengths: (runs, episodes) steps taken per run and episode, every run of the
    batch (e.g. agents × seeds flattened). Returns a dict with ``runs``, ``episodes``,
    ``taken`` (run-steps taken / computed without compaction) and ``schedules``: per
    fraction list, its ``sub_batches`` and ``computed`` (run-steps computed / computed
    without compaction)."""
    from apfjax import compaction  # jax comes with it: only load it when asked

    lengths = np.asarray(lengths).astype(np.int64)
    if lengths.ndim != 2 or lengths.size == 0:
        raise ValueError(f"lengths must be (runs, episodes), got shape {lengths.shape}")
    full = compaction.rows_stepped(lengths, ()).sum()
    out = {"runs": lengths.shape[0], "episodes": lengths.shape[1],
           "taken": float(lengths.sum() / full), "schedules": []}
    for fractions in fraction_lists:
        fractions = tuple(float(f) for f in fractions)
        sizes = compaction.sizes(lengths.shape[0], fractions)
        rows = compaction.rows_stepped(lengths, sizes).sum()
        out["schedules"].append({"fractions": list(fractions), "sub_batches": list(sizes),
                                 "computed": float(rows / full)})
    return out


def run_work(run_dir, fraction_lists: Sequence[tuple] = DEFAULT_FRACTIONS) -> dict:
    """compaction_work() of the ``length`` array of RUN_DIR/metrics.npz, all its
    agents and seeds taken as one batch (as the trainer runs them)."""
    lengths = io_utils.load_metrics(str(run_dir))["length"]
    return compaction_work(lengths.reshape(-1, lengths.shape[-1]), fraction_lists)


def _fractions(text: str) -> tuple:
    try:
        values = tuple(float(f) for f in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of fractions") from None
    if any(not 0.0 < f < 1.0 for f in values) or any(b >= a for a, b in zip(values, values[1:])):
        raise argparse.ArgumentTypeError(f"{text!r}: fractions must be strictly decreasing, in (0, 1)")
    return values


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m apfjax.analysis.work",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directory with metrics.npz")
    parser.add_argument("--fractions", nargs="+", type=_fractions, default=list(DEFAULT_FRACTIONS),
                        metavar="F1,F2,...", help="compaction schedules to replay "
                        "(default: 0.5  0.5,0.25  0.5,0.25,0.125  0.75,0.5,0.25)")
    args = parser.parse_args(argv)
    for run in args.runs:
        try:
            w = run_work(run, args.fractions)
        except (OSError, KeyError, ValueError) as err:
            print(f"work: {run}: {err}", file=sys.stderr)
            return 2
        print(f"{run}: {w['runs']} runs, {w['episodes']} episodes; "
              f"run-steps taken / computed without compaction = {w['taken']:.3f}")
        for s in w["schedules"]:
            print(f"  compaction {s['fractions']} (sub-batches {s['sub_batches']}): "
                  f"computed {s['computed']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
