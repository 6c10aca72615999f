"""Orbax checkpoints of the whole train state, the metrics so far and the progress.

Orbax writes each step into a temporary folder and renames it when complete, so a
run killed mid-save (even ``kill -9``) resumes from the last complete checkpoint.
"""

from __future__ import annotations

import os

import jax
import orbax.checkpoint as ocp


def manager(directory: str, keep: int = 2) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def save(mngr: ocp.CheckpointManager, step: int, state, metrics: dict, progress: dict) -> None:
    """Write checkpoint ``step`` (= episodes done) and wait until it is on disk."""
    mngr.save(
        step,
        args=ocp.args.Composite(
            state=ocp.args.StandardSave(state),
            episode_metrics=ocp.args.StandardSave(metrics),
            progress=ocp.args.JsonSave(progress),
        ),
    )
    mngr.wait_until_finished()


def restore_latest(mngr: ocp.CheckpointManager, state_like, metrics_like: dict):
    """(state, metrics, progress) of the newest complete checkpoint, or None.

    ``state_like`` fixes structure, shapes, dtypes and shardings of the result."""
    step = mngr.latest_step()
    if step is None:
        return None
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, state_like)
    restored = mngr.restore(
        step,
        args=ocp.args.Composite(
            state=ocp.args.StandardRestore(abstract),
            episode_metrics=ocp.args.StandardRestore(metrics_like),
            progress=ocp.args.JsonRestore(),
        ),
    )
    return restored["state"], restored["episode_metrics"], restored["progress"]
