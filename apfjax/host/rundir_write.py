"""The writes into run directories during and after training (``rundir`` holds the
checks made before them, ``apfjax.run_files`` the files): a command's first write,
each chunk's checkpoint, metrics and run info, and at the end metrics.csv and the final
greedy actors.

A *point* is one directory's config among those trained as one batch; its runs are
rows [p × per_point, (p + 1) × per_point) of the batch (``experiment.Layout``).
"""

from __future__ import annotations

import os
import shutil
from typing import Any

import jax
import numpy as np

from apfjax import run_files, seeds
from apfjax.host import checkpoint, provenance
from apfjax.metric_names import NAMES as METRIC_NAMES


def first_write(plan, argv, started: float) -> Any:
    """This command's first writes to a directory (``plan``: a ``runner.Plan``):
    config.yaml, command.txt (``started``: when the command started, seconds since the
    epoch), and the checkpoints newer than the restored one (unreadable) out of the way.
    Returns the directory's checkpoint manager."""
    _command_files(plan, argv, started)
    return checkpoint.manager(run_files.checkpoint_dir(plan.out), keep=plan.cfg.train.keep_checkpoints)


def _command_files(plan, argv, started: float) -> None:
    os.makedirs(plan.out, exist_ok=True)
    run_files.write_config(plan.out, plan.cfg)
    provenance.record_command(plan.out, argv, started=started)
    ckpt_dir = run_files.checkpoint_dir(plan.out)
    for step in plan.stale:
        shutil.rmtree(os.path.join(ckpt_dir, str(step)), ignore_errors=True)


def save_diverged(plan, mngr, argv, started: float, i: int, layout, metrics: dict, segments: list,
                  record: dict) -> None:
    """Point ``i`` went NaN/inf at episode ``record["episode"]``: its directory keeps
    config.yaml and command.txt (written now if this command has not written them,
    ``mngr`` None), metrics.npz and metrics.csv of the episodes before that one, and
    run_info.json with ``diverged`` = ``record`` (agent, seed id, episode). Its
    checkpoints stay as they are."""
    if mngr is None:
        _command_files(plan, argv, started)
    keep = record["episode"]
    arrays = {k: v[..., :keep] for k, v in point_arrays(layout, metrics)[i].items() if k in METRIC_NAMES}
    run_files.write_metrics(plan.out, layout.agents, arrays, keep, seed_ids=seeds.of_config(plan.cfg))
    provenance.write_run_info(plan.out, segments, plan.n_runs, keep, diverged=record)


def save_point(plan, mngr, i: int, per_point: int, host, metrics: dict, layout, point: dict, done: int,
               segment: dict, greedy: dict | None) -> None:
    """Point ``i``'s checkpoint at ``done`` episodes (its rows of the host state and
    metrics), metrics.npz (with the greedy evaluation's arrays once there are some)
    and run_info.json. ``point``: the point's arrays, ``point_arrays(layout, metrics)[i]``."""
    sl = slice(i * per_point, (i + 1) * per_point)
    segments = plan.segments + [dict(segment)]
    progress = {"episodes_done": done, "n_runs": per_point, "segments": segments}
    checkpoint.save(mngr, done, jax.tree.map(lambda x: x[sl], host), {k: v[sl, :done] for k, v in metrics.items()},
                    progress)
    arrays = {k: point[k] for k in METRIC_NAMES}
    run_files.write_metrics(plan.out, layout.agents, arrays, done, csv_too=False, greedy=greedy,
                            seed_ids=seeds.of_config(plan.cfg))
    provenance.write_run_info(plan.out, segments, per_point, done)


def unchanged(plan, report: bool) -> bool:
    """Whether a resume of the finished run ``plan`` (a ``runner.Plan``) has nothing to
    write: the same config, and (when it would write the report, ``report``) a report
    there already."""
    return plan.old_config == plan.cfg and not (report and not run_files.has(plan.out, run_files.REPORT))


def finish_without_training(plan, argv, report: bool = False) -> bool:
    """A resume with nothing to train. Writes nothing when the run is ``unchanged``;
    else config.yaml where the config differs (report.*, train.keep_checkpoints) and
    this command into command.txt, for the report (``report``) the caller writes next.
    Returns whether it wrote (and so whether the report is to be written)."""
    if unchanged(plan, report):
        return False
    if plan.old_config != plan.cfg:
        run_files.write_config(plan.out, plan.cfg)
    provenance.record_command(plan.out, argv)
    return True


def point_arrays(layout, metrics: dict) -> list[dict]:
    """Metrics (runs, episodes) -> per point {name: (agents, seeds, episodes)}."""
    split = {k: layout.split(np.asarray(v)[: layout.n_runs]) for k, v in metrics.items()}
    return [{k: split[k][p] for k in split} for p in range(len(layout.points))]


def point_result(layout, metrics: dict, p: int, done: int) -> dict:
    """Point ``p``'s metrics over the first ``done`` episodes."""
    return {k: v[..., :done] for k, v in point_arrays(layout, metrics)[p].items()}


def write_points(layout, out_dirs, metrics: dict, done: int, greedy: list | None) -> None:
    """Each point's metrics.npz and metrics.csv (and greedy.csv: ``greedy``, per point
    its greedy evaluation's arrays, or None)."""
    for p, (out, arrays) in enumerate(zip(out_dirs, point_arrays(layout, metrics))):
        run_files.write_metrics(out, layout.agents, arrays, done, greedy=None if greedy is None else greedy[p],
                                seed_ids=seeds.of_config(layout.points[p]))


def write_actors(layout, out_dirs, program, state, done: int) -> None:
    """Each point's final greedy actors into OUT/actors.npz (small; see
    ``policies/actors.py``), through the agent contract of ``program`` (a ``train.Train``)."""
    from apfjax.policies import actors as policy

    env, per_point = program.env, len(layout.agents) * layout.seeds
    for p, (cfg, out) in enumerate(zip(layout.points, out_dirs)):
        policy.write_from_state(out, cfg, layout.agents, layout.seeds, program.agent, state.agent, p * per_point,
                                done, env.observation_size, env.action_size)
