"""Pool run directories of one config that differ only in their seeds into one.

``pool([A, B], OUT)`` writes OUT/metrics.npz with the parts' seeds concatenated in
the order given (arrays (agents, seeds_A + seeds_B, episodes), and the greedy evaluation's
(agents, seeds_A + seeds_B, goals) when every part has it; ``seed_ids``, the parts' seed
ids in that order; compressed), OUT/config.yaml
(the parts' config with ``train.seeds`` summed, and ``pooled_from`` naming each part
and its seed ids), OUT/command.txt, and then the report of OUT. A run with
``train.seed=s, seeds=n`` holds seed ids s..s+n-1 (see ``experiment``), so parts
with disjoint ranges pool into exactly the run of their union.
"""

from __future__ import annotations

import os
import zipfile
from typing import Sequence

import numpy as np
import yaml

from apfjax import config, io_utils, seeds
from apfjax.host import provenance, rundir
from apfjax.errors import UserError
from apfjax.metric_names import AGENTS, SEED_IDS

SEED_FIELDS = ("train.seed", "train.seeds")  # the fields pooled parts may differ in


def read_metrics(run_dir: str) -> dict:
    """``run_dir/metrics.npz`` with its arrays checked; a missing or unreadable file
    raises ``UserError`` in one line."""
    path = os.path.join(run_dir, "metrics.npz")
    if not os.path.isdir(run_dir):
        raise UserError(f"{run_dir} is not a directory; allowed: a run directory (with metrics.npz)")
    if not os.path.exists(path):
        raise UserError(f"{path} not found; allowed: a run directory that has finished at least one chunk")
    try:
        metrics = io_utils.load_metrics(run_dir)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise UserError(f"{path} can't be read ({type(err).__name__}: {str(err).splitlines()[0][:120]}); "
                        "allowed: a metrics.npz written by apfjax") from None
    missing = [k for k in ("agents", *io_utils.METRIC_NAMES) if k not in metrics]
    if missing:
        raise UserError(f"{path} lacks the array {missing[0]!r}; allowed: a metrics.npz written by apfjax")
    shape = metrics["env_return"].shape
    if len(shape) != 3 or shape[0] != len(metrics["agents"]):
        raise UserError(f"{path}: env_return has shape {shape}; allowed: (agents, seeds, episodes)")
    if SEED_IDS in metrics and metrics[SEED_IDS].shape != shape[1:2]:
        raise UserError(f"{path}: seed_ids has shape {metrics[SEED_IDS].shape}; allowed: ({shape[1]},), one id "
                        "per seed")
    return metrics


def check_parts(run_dirs: Sequence[str]) -> tuple[list[config.Config], list[dict], list[list[int]]]:
    """Each part's (config, metrics, seed ids), refusing parts that can't be pooled: another
    config (naming the field), unfinished, or overlapping seed ids."""
    if len(set(map(os.path.abspath, run_dirs))) != len(run_dirs):
        raise UserError("report: a run directory is given twice; allowed: distinct run directories")
    cfgs, parts = [], []
    for d in run_dirs:
        metrics = read_metrics(d)
        if not os.path.exists(os.path.join(d, "config.yaml")):
            raise UserError(f"{d} has no config.yaml; allowed: run directories written by apfjax")
        cfg = rundir.read_run_config(d)
        episodes = metrics["env_return"].shape[-1]
        if episodes != cfg.train.episodes or metrics["env_return"].shape[1] != cfg.train.seeds:
            raise UserError(f"{d} holds {episodes} of its {cfg.train.episodes} episodes; allowed: finished runs")
        cfgs.append(cfg)
        parts.append(metrics)
    for d, cfg in zip(run_dirs[1:], cfgs[1:]):
        diff = [f"{k}: {config.show(a)} -> {config.show(b)}" for k, a, b in config.differences(cfgs[0], cfg)
                if k not in SEED_FIELDS]
        if diff:
            raise UserError(f"{d} can't be pooled with {run_dirs[0]}: their configs differ in " + "; ".join(diff)
                            + f" (allowed to differ: {', '.join(SEED_FIELDS)})")
    # each part's seed ids: its metrics.npz's, or (a file written without them) its config's
    ids = [seeds.of_metrics(m, seeds.of_config(c), c.train.seeds) for c, m in zip(cfgs, parts)]
    for i in range(len(cfgs)):
        for j in range(i):
            if set(ids[i]) & set(ids[j]):
                raise UserError(f"{run_dirs[i]} (seed ids {seeds.shown(ids[i])}) overlaps {run_dirs[j]} "
                                f"(seed ids {seeds.shown(ids[j])}); allowed: disjoint seed ranges "
                                "(train.seed .. train.seed + train.seeds - 1)")
    return cfgs, parts, ids


def pool(run_dirs: Sequence[str], out: str, argv: Sequence[str] | None = None, *, csv: bool = True,
         recorded: Sequence[str] | None = None) -> dict:
    """Pool ``run_dirs`` into ``out`` (a new or empty directory) and write its report.
    Every check runs before anything is written. Returns the report's statistics.

    ``csv``: also write metrics.csv; ``recorded``: how ``pooled_from`` names the parts
    (default: their absolute paths; a sweep gives them relative to ``out``)."""
    import sys

    run_dirs = list(run_dirs)
    rundir.check_writable(out)
    if os.path.isdir(out) and os.listdir(out):
        raise UserError(f"--out {out} is not empty; allowed: a new or empty directory for the pooled report")
    cfgs, parts, ids = check_parts(run_dirs)
    agents = [str(a) for a in parts[0][AGENTS]]
    # every array with a seed axis, e.g. a greedy evaluation's (agents, seeds, goals) too
    shared = [k for k in parts[0] if k not in (AGENTS, SEED_IDS) and all(k in m for m in parts[1:])]
    pooled = {k: np.concatenate([m[k] for m in parts], axis=1) for k in shared}
    seed_ids = np.asarray([i for part_ids in ids for i in part_ids], np.int32)
    cfg = cfgs[0].replace(**{"train.seeds": sum(c.train.seeds for c in cfgs)})
    names = [os.path.abspath(d) for d in run_dirs] if recorded is None else list(recorded)
    raw = {"pooled_from": [{"dir": name, "train.seed": c.train.seed, "train.seeds": c.train.seeds}
                           for name, c in zip(names, cfgs)], **config.to_dict(cfg)}
    head = (f"# {len(run_dirs)} run directories pooled, seeds concatenated in this order (pooled_from); "
            "train.seeds is their total\n")

    os.makedirs(out, exist_ok=True)
    if csv:  # metrics.csv, greedy.csv when the parts have a greedy evaluation (and a first npz)
        greedy = {k: pooled[k] for k in io_utils.GREEDY_NAMES} if set(io_utils.GREEDY_NAMES) <= set(pooled) else None
        io_utils.write_metrics(out, agents, pooled, cfg.train.episodes, greedy=greedy, seed_ids=seed_ids)
    with io_utils.atomic_path(os.path.join(out, "metrics.npz")) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **{AGENTS: np.asarray(agents), SEED_IDS: seed_ids}, **pooled)
    io_utils.write_text(os.path.join(out, "config.yaml"), head + yaml.safe_dump(raw, sort_keys=False))
    provenance.record_command(out, list(sys.argv if argv is None else argv),
                              rerun="python run.py report " + " ".join(run_dirs) + " --out NEW_DIR")
    notes = list(dict.fromkeys(n for d in run_dirs for n in provenance.read_notes(d)))
    if notes:  # a caveat about any part holds for the pooled runs; the report repeats it
        io_utils.write_json(os.path.join(out, "run_info.json"), {"notes": notes, "pooled_from": names})
    from apfjax.analysis.report import write_report

    return write_report(out)
