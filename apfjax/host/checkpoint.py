"""Orbax checkpoints of one run directory: its runs' train state, their metrics so far
and the progress (episodes done, the run's timing segments), as host arrays.

Orbax writes each step into a temporary folder and renames it when complete, so a
run killed mid-save (even ``kill -9``) resumes from the last complete checkpoint. A
complete checkpoint that can't be read (a damaged disk, a truncated copy) is skipped
for the newest one that can: each step folder gets ``sha256.json`` (its files' sizes
and digests) once orbax has finished it, and a step whose files no longer match is
not handed to orbax at all (a failed tensorstore read leaves callbacks that print
tracebacks long after the error). Host (numpy) arrays make a checkpoint independent of
the devices that wrote it, so a run may resume on another number of devices.
"""

from __future__ import annotations

import hashlib
import json
import os
from typing import Callable

import jax
import numpy as np
import orbax.checkpoint as ocp

from apfjax.errors import UserError


def manager(directory: str, keep: int = 2, create: bool = True) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=keep, enable_async_checkpointing=False, create=create)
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
    folder = _step_dir(mngr, step)
    from apfjax.io_utils import write_text

    write_text(os.path.join(folder, DIGESTS), json.dumps(_digests(folder)))


DIGESTS = "sha256.json"


def _step_dir(mngr: ocp.CheckpointManager, step: int) -> str:
    return os.path.join(str(mngr.directory), str(step))


def _digests(folder: str) -> dict:
    out = {}
    for root, _, names in os.walk(folder):
        for name in names:
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if rel == DIGESTS:
                continue
            with open(path, "rb") as fh:
                out[rel] = [os.path.getsize(path), hashlib.file_digest(fh, "sha256").hexdigest()]
    return out


def damage(folder: str) -> str | None:
    """What no longer matches ``sha256.json`` in a step folder (None: intact or unrecorded)."""
    try:
        with open(os.path.join(folder, DIGESTS)) as fh:
            recorded = json.load(fh)
    except (OSError, ValueError):
        return None  # saved, but killed before its digests were written: let orbax try
    for rel, (size, digest) in sorted(recorded.items()):
        path = os.path.join(folder, rel)
        if not os.path.exists(path):
            return f"{rel} is missing"
        if os.path.getsize(path) != size:
            return f"{rel} has {os.path.getsize(path)} bytes, {size} when saved"
        with open(path, "rb") as fh:
            if hashlib.file_digest(fh, "sha256").hexdigest() != digest:
                return f"{rel} differs from its sha256 when saved"
    return None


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
        later = f"resuming from checkpoint {found[i + 1]} instead" if i + 1 < len(found) else "no older one"
        problem = damage(_step_dir(mngr, step))
        if problem is not None:
            say(f"checkpoint {step} in {directory} can't be read ({problem}); {later}")
            continue
        try:
            return (step, *restore(mngr, step, state_like, metrics_like(step)))
        except Exception as err:  # noqa: BLE001 - any failure to read means: try the previous one
            first = (str(err).strip().splitlines() or [""])[0][:160]
            say(f"checkpoint {step} in {directory} can't be read ({type(err).__name__}: {first}); {later}")
    raise UserError(f"no readable checkpoint in {directory} (steps found: {sorted(found)}); "
                    "allowed: a run directory with at least one complete checkpoint")


def restore_state(directory: str, step: int, state_like):
    """The train state of checkpoint ``step`` in ``directory`` as numpy arrays (only the
    state: not its metrics or progress). Raises ``UserError`` in one line if that step
    is not on disk, no longer matches its digests, or can't be read."""
    mngr = manager(directory, create=False)
    found = sorted(mngr.all_steps())
    if step not in found:
        raise UserError(f"--checkpoint {step}: no such checkpoint in {directory}; allowed: {found}")
    problem = damage(_step_dir(mngr, step))
    if problem is not None:
        raise UserError(f"--checkpoint {step} in {directory} can't be read ({problem})")
    try:
        restored = mngr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(_abstract(state_like))))
    except Exception as err:  # noqa: BLE001 - e.g. deleted by a training run that goes on
        first = (str(err).strip().splitlines() or [""])[0][:160]
        raise UserError(f"--checkpoint {step} in {directory} can't be read ({type(err).__name__}: {first})") from None
    return restored["state"]
