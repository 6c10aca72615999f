"""How much stepping ``train.compaction`` would save on a finished run's trajectories.

    python benchmarks/compaction_work.py RUN_DIR [RUN_DIR ...] [--fractions 0.5,0.25 ...]

Reads ``metrics.npz`` (episode lengths of every run) and prints, per fraction list,
the run-steps computed (``compaction.rows_stepped``) relative to no compaction, next
to the run-steps actually taken (the floor). This counts work, not time: what a
run-step costs at a smaller batch is for a GPU benchmark to say. The lengths are the
uncompacted run's; with compaction the trajectories round differently and differ.
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from apfjax import compaction, io_utils  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--fractions", nargs="+", default=["0.5", "0.5,0.25", "0.5,0.25,0.125", "0.75,0.5,0.25"])
    args = parser.parse_args()
    for run in args.runs:
        lengths = io_utils.load_metrics(run)["length"].astype(np.int64)
        lengths = lengths.reshape(-1, lengths.shape[-1])  # (agents x seeds, episodes)
        full = compaction.rows_stepped(lengths, ()).sum()
        print(f"{run}: {lengths.shape[0]} runs, {lengths.shape[1]} episodes; "
              f"run-steps taken / computed without compaction = {lengths.sum() / full:.3f}")
        for text in args.fractions:
            fractions = tuple(float(f) for f in text.split(","))
            sizes = compaction.sizes(lengths.shape[0], fractions)
            rows = compaction.rows_stepped(lengths, sizes).sum()
            print(f"  compaction {list(fractions)} (sub-batches {list(sizes)}): computed {rows / full:.3f}")


if __name__ == "__main__":
    main()
