"""Orbax checkpoints of one run directory: its runs' train state, their metrics so far
and the progress (episodes done, the run's timing segments), as host arrays.

Orbax writes each step into a temporary folder and renames it when complete, so a
run killed mid-save (even ``kill -9``) resumes from the last complete checkpoint. A
complete checkpoint that can't be read (a damaged disk, a truncated copy) is skipped
for the newest one that can. Host (numpy) arrays make a checkpoint independent of
the devices that wrote it, so a run may resume on another number of devices.
"""

from __future__ import annotations

import os
from typing import Callable

import jax
import numpy as np
import orbax.checkpoint as ocp

from apfjax.errors import UserError


def manager(directory: str, keep: int = 2, create: bool = True) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False, create=create)
    return ocp.CheckpointManager(os.path.abspath(directory), options=options)


def steps(directory: str) -> list[int]:
    """Steps (= episodes done) of the complete checkpoints in ``directory``, oldest first;
    [] if there is none. Reads only the folder names."""
    if not os.path.isdir(directory):
        return []
    return sorted(manager(directory, create=False).all_steps())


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


def _abstract(tree):
    return jax.tree.map(lambda x: jax.ShapeDtypeStruct(np.shape(x), x.dtype), tree)


def restore(mngr: ocp.CheckpointManager, step: int, state_like, metrics_like: dict):
    """(state, metrics, progress) of checkpoint ``step`` as numpy arrays.

    ``state_like`` and ``metrics_like`` (arrays or ShapeDtypeStructs) fix structure,
    shapes and dtypes."""
    restored = mngr.restore(
        step,
        args=ocp.args.Composite(
            state=ocp.args.StandardRestore(_abstract(state_like)),
            episode_metrics=ocp.args.StandardRestore(_abstract(metrics_like)),
            progress=ocp.args.JsonRestore(),
        ),
    )
    return restored["state"], restored["episode_metrics"], restored["progress"]


def restore_newest(directory: str, state_like, metrics_like: Callable[[int], dict], say: Callable[[str], None]):
    """(step, state, metrics, progress) of the newest checkpoint in ``directory`` that
    can be read; ``metrics_like(step)`` gives the metrics' shapes at that step. Each
    unreadable one is reported through ``say`` in one line. Raises ``UserError`` if
    none can be read."""
    mngr = manager(directory, create=False)
    found = sorted(mngr.all_steps(), reverse=True)
    for i, step in enumerate(found):
        try:
            return (step, *restore(mngr, step, state_like, metrics_like(step)))
        except Exception as err:  # noqa: BLE001 - any failure to read means: try the previous one
            first = (str(err).strip().splitlines() or [""])[0][:160]
            later = f"resuming from checkpoint {found[i + 1]} instead" if i + 1 < len(found) else "no older one"
            say(f"checkpoint {step} in {directory} can't be read ({type(err).__name__}: {first}); {later}")
    raise UserError(f"no readable checkpoint in {directory} (steps found: {sorted(found)}); "
                    "allowed: a run directory with at least one complete checkpoint")
