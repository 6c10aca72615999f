"""How much stepping ``train.compaction`` would save on a finished run's episodes.

    python -m apfjax.analysis.work RUN_DIR [RUN_DIR ...] [--fractions 0.5,0.25 ...]
        [--chunk-episodes N]

Reads the episode lengths in ``metrics.npz`` and, per list of fractions, gives the
run-steps computed (``schedule.rows_stepped``: a masked run in the batch counts)
relative to no compaction, next to the run-steps actually taken (the floor). This
counts work, not time: what a run-step costs at a smaller batch is for a benchmark
on the device to say. The lengths are those of the run as it ran; a run trained with
other compaction rounds differently and its trajectories differ.

It also replays a loop that this trainer does not use, *per-run episodes*: each run
resets as soon as its own episode ends, so a chunk of N episodes lasts as long as the
run whose N episodes take the most steps (``per_run_episodes_work``). A run that never
learns takes the whole time limit in every episode, so that loop computes nearly as
many steps as the episode-synchronous one.
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence

import numpy as np

from apfjax import config, run_files
from apfjax.core import schedule

__all__ = ["DEFAULT_FRACTIONS", "compaction_work", "parse_schedule", "per_run_episodes_work", "run_work", "main"]

DEFAULT_FRACTIONS = ((0.5,), (0.5, 0.25), (0.5, 0.25, 0.125), (0.75, 0.5, 0.25))


def compaction_work(lengths, fraction_lists: Sequence[tuple] = DEFAULT_FRACTIONS) -> dict:
    """lengths: (runs, episodes) steps taken per run and episode, every run of the
    batch (e.g. agents × seeds flattened). Returns a dict with ``runs``, ``episodes``,
    ``taken`` (run-steps taken / computed without compaction) and ``schedules``: per
    fraction list, its ``sub_batches`` and ``computed`` (run-steps computed / computed
    without compaction)."""
    lengths = np.asarray(lengths).astype(np.int64)
    if lengths.ndim != 2 or lengths.size == 0:
        raise ValueError(f"lengths must be (runs, episodes), got shape {lengths.shape}")
    full = schedule.rows_stepped(lengths, ()).sum()
    out = {"runs": lengths.shape[0], "episodes": lengths.shape[1],
           "taken": float(lengths.sum() / full), "schedules": []}
    for fractions in fraction_lists:
        fractions = tuple(fractions)
        sizes = schedule.sizes(lengths.shape[0], fractions)
        rows = schedule.rows_stepped(lengths, sizes).sum()
        out["schedules"].append({"fractions": list(fractions), "sub_batches": list(sizes),
                                 "computed": float(rows / full)})
    return out


def per_run_episodes_work(lengths, chunk_episodes: int) -> float:
    """Run-steps a per-run-episode loop computes, relative to the episode-synchronous
    loop without compaction. lengths: (runs, episodes). Per chunk of
    ``chunk_episodes`` episodes, that loop takes max over runs of the chunk's summed
    lengths loop steps, each computing every run; the synchronous loop takes the sum
    over episodes of the longest run's length."""
    lengths = np.asarray(lengths).astype(np.int64)
    if chunk_episodes < 1:
        raise ValueError(f"chunk_episodes={chunk_episodes} must be a positive integer")
    episodes = lengths.shape[1]
    per_run = sum(int(lengths[:, s:s + chunk_episodes].sum(axis=1).max()) for s in range(0, episodes, chunk_episodes))
    synchronous = int(lengths.max(axis=0).sum())
    return per_run / synchronous


def run_work(run_dir, fraction_lists: Sequence[tuple] = DEFAULT_FRACTIONS, chunk_episodes: int | None = None) -> dict:
    """compaction_work() of the ``length`` array of RUN_DIR/metrics.npz, all its
    agents and seeds taken as one batch (as the trainer runs them), plus
    ``per_run_episodes``: per_run_episodes_work() with the run's ``train.chunk_episodes``
    (or ``chunk_episodes``, or all episodes in one chunk when the run has no config)."""
    lengths = run_files.read_metrics(str(run_dir), needed=("length",))["length"]
    lengths = lengths.reshape(-1, lengths.shape[-1])
    out = compaction_work(lengths, fraction_lists)
    if chunk_episodes is None:
        chunk_episodes = _chunk_episodes(run_dir) or lengths.shape[1]
    out["chunk_episodes"] = int(chunk_episodes)
    out["per_run_episodes"] = per_run_episodes_work(lengths, chunk_episodes)
    return out


def _chunk_episodes(run_dir) -> int | None:
    """The run's ``train.chunk_episodes`` (None: the directory has no config)."""
    raw = run_files.read_config_mapping(str(run_dir), required=False)
    return config.checked_section("train", raw.get("train")).chunk_episodes if raw else None


def parse_schedule(text: str) -> tuple:
    """'0.5,0.25' or '16,4' (run counts) or a mix -> the schedule as train.compaction takes it."""
    try:
        values = tuple(int(f) if f.strip().isdigit() else float(f) for f in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of fractions or run counts") from None
    if not config.compaction_schedule_ok(values):
        raise argparse.ArgumentTypeError(f"{text!r}: fractions in (0, 1) and run counts >= 1, each kind "
                                         "strictly decreasing")
    return values


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m apfjax.analysis.work",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directory with metrics.npz")
    parser.add_argument("--fractions", nargs="+", type=parse_schedule, default=list(DEFAULT_FRACTIONS),
                        metavar="F1,F2,...", help="compaction schedules to replay, fractions or run "
                        "counts (default: 0.5  0.5,0.25  0.5,0.25,0.125  0.75,0.5,0.25)")
    parser.add_argument("--chunk-episodes", type=int, default=None, metavar="N",
                        help="chunk length for the per-run-episode replay (default: the run's train.chunk_episodes)")
    args = parser.parse_args(argv)
    if args.chunk_episodes is not None and args.chunk_episodes < 1:
        parser.error(f"--chunk-episodes={args.chunk_episodes}: allowed values are integers >= 1")
    for run in args.runs:
        try:
            w = run_work(run, args.fractions, args.chunk_episodes)
        except (OSError, KeyError, ValueError) as err:
            print(f"work: {run}: {err}", file=sys.stderr)
            return 2
        print(f"{run}: {w['runs']} runs, {w['episodes']} episodes; "
              f"run-steps taken / computed without compaction = {w['taken']:.3f}")
        for s in w["schedules"]:
            print(f"  compaction {s['fractions']} (sub-batches {s['sub_batches']}): "
                  f"computed {s['computed']:.3f}")
        print(f"  per-run episodes (chunks of {w['chunk_episodes']}): computed {w['per_run_episodes']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
