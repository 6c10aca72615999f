"""Pool run directories of one config that differ only in their seeds into one.

``pool([A, B], OUT)`` writes OUT's metrics.npz with the parts' seeds concatenated in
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
from typing import Sequence

import numpy as np

from apfjax import config, run_files, seeds
from apfjax.host import provenance, rundir
from apfjax.errors import UserError
from apfjax.metric_names import AGENTS, GREEDY as GREEDY_NAMES, NAMES as METRIC_NAMES, SEED_IDS

SEED_FIELDS = ("train.seed", "train.seeds")  # the fields pooled parts may differ in


def check_parts(run_dirs: Sequence[str], metrics: Sequence[dict] | None = None
                ) -> tuple[list[config.Config], list[dict], list[list[int]]]:
    """Each part's (config, metrics, seed ids), refusing parts that can't be pooled: another
    config (naming the field), unfinished, other agents (or another order of them), or
    overlapping seed ids. ``metrics``: each part's metrics.npz as a caller has read it
    already (None: read here)."""
    if len(set(map(os.path.abspath, run_dirs))) != len(run_dirs):
        raise UserError("report: a run directory is given twice; allowed: distinct run directories")
    cfgs, parts = [], []
    for i, d in enumerate(run_dirs):
        metrics_d = run_files.read_metrics(d) if metrics is None else metrics[i]
        run_files.require_arrays(d, metrics_d, METRIC_NAMES)
        if not run_files.has(d, run_files.CONFIG):
            raise UserError(f"{d} has no {run_files.CONFIG}; allowed: run directories written by apfjax")
        cfg = run_files.read_config(d)
        episodes = metrics_d["env_return"].shape[-1]
        if episodes != cfg.train.episodes or metrics_d["env_return"].shape[1] != cfg.train.seeds:
            raise UserError(f"{d} holds {episodes} of its {cfg.train.episodes} episodes; allowed: finished runs")
        cfgs.append(cfg)
        parts.append(metrics_d)
    for d, cfg in zip(run_dirs[1:], cfgs[1:]):
        diff = config.changes(cfgs[0], cfg, ignore=SEED_FIELDS)
        if diff:
            raise UserError(f"{d} can't be pooled with {run_dirs[0]}: their configs differ in " + "; ".join(diff)
                            + f" (allowed to differ: {', '.join(SEED_FIELDS)})")
    first = [str(a) for a in parts[0][AGENTS]]
    for d, m in zip(run_dirs[1:], parts[1:]):  # agent i of every part is one arm: its seeds pair by id
        agents = [str(a) for a in m[AGENTS]]
        if agents != first:
            raise UserError(f"{run_files.path(d, run_files.METRICS)} lists the agents {agents}, {run_dirs[0]} "
                            f"{first}; allowed: parts with the same agents in the same order")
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
         recorded: Sequence[str] | None = None, metrics: Sequence[dict] | None = None) -> dict:
    """Pool ``run_dirs`` into ``out`` (a new or empty directory) and write its report.
    Every check runs before anything is written. Returns the report's statistics.

    ``csv``: also write metrics.csv; ``recorded``: how ``pooled_from`` names the parts
    (default: their absolute paths; a sweep gives them relative to ``out``); ``metrics``:
    each part's metrics.npz as the caller has read it (None: read here). The report is
    made from the pooled arrays in memory, so each file is read once."""
    import sys

    run_dirs = list(run_dirs)
    rundir.check_writable(out)
    if os.path.isdir(out) and os.listdir(out):
        raise UserError(f"--out {out} is not empty; allowed: a new or empty directory for the pooled report")
    cfgs, parts, ids = check_parts(run_dirs, metrics)
    notes = list(dict.fromkeys(n for d in run_dirs for n in run_files.read_run_info(d).get("notes", [])))
    agents = [str(a) for a in parts[0][AGENTS]]
    # every array with a seed axis, e.g. a greedy evaluation's (agents, seeds, goals) too
    shared = [k for k in parts[0] if k not in (AGENTS, SEED_IDS) and all(k in m for m in parts[1:])]
    pooled = {k: np.concatenate([m[k] for m in parts], axis=1) for k in shared}
    seed_ids = np.asarray([i for part_ids in ids for i in part_ids], np.int32)
    cfg = cfgs[0].replace(**{"train.seeds": sum(c.train.seeds for c in cfgs)})
    names = [os.path.abspath(d) for d in run_dirs] if recorded is None else list(recorded)
    pooled_from = [{"dir": name, "train.seed": c.train.seed, "train.seeds": c.train.seeds}
                   for name, c in zip(names, cfgs)]

    os.makedirs(out, exist_ok=True)
    if csv:  # metrics.csv, greedy.csv when the parts have a greedy evaluation (and a first npz)
        greedy = {k: pooled[k] for k in GREEDY_NAMES} if set(GREEDY_NAMES) <= set(pooled) else None
        run_files.write_metrics(out, agents, pooled, cfg.train.episodes, greedy=greedy, seed_ids=seed_ids)
    run_files.write_metrics_file(out, {AGENTS: np.asarray(agents), SEED_IDS: seed_ids, **pooled}, compressed=True)
    run_files.write_config(out, cfg, pooled_from=pooled_from)
    provenance.record_command(out, list(sys.argv if argv is None else argv),
                              rerun="python run.py report " + " ".join(run_dirs) + " --out NEW_DIR")
    if notes:  # a caveat about any part holds for the pooled runs; the report repeats it
        run_files.write_run_info(out, {"notes": notes, "pooled_from": names})
    from apfjax.analysis.report import write_report

    return write_report(out, metrics={AGENTS: np.asarray(agents), SEED_IDS: seed_ids, **pooled})
