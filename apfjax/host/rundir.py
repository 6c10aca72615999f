"""What a run directory holds, and the checks made before writing to it (no JAX).

A run directory: ``config.yaml``, ``command.txt``, ``checkpoints/<episodes done>/`` (the newest two),
``metrics.npz`` (+ ``metrics.csv``, ``greedy.csv``), ``run_info.json`` and the report.
The checks here read only files and folder names, so a refused command stops in well
under a second, before JAX starts.
"""

from __future__ import annotations

import json
import os

from apfjax import config
from apfjax.config import read_run_config  # noqa: F401 (part of this module's API)
from apfjax.errors import UserError


def checkpoint_steps(run_dir: str) -> list[int]:
    """Episodes done at each complete checkpoint, oldest first (orbax names a finished
    step folder by its number; one being written carries a temporary suffix)."""
    folder = os.path.join(run_dir, "checkpoints")
    if not os.path.isdir(folder):
        return []
    return sorted(int(n) for n in os.listdir(folder) if n.isdigit() and os.path.isdir(os.path.join(folder, n)))


def check_writable(path: str) -> None:
    """Refuse a path that exists as a file, or whose nearest existing folder can't be written."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise UserError(f"--out {path} is a file; allowed: a directory")
    check_creatable(path, "allowed: a directory you can write to")


def check_creatable(path: str, allowed: str, folder: str | None = None) -> None:
    """Refuse ``--out path`` whose nearest existing folder (``folder`` or above; default
    ``path`` itself) is a file or can't be written (``allowed``: the refusal's last part)."""
    probe = os.path.abspath(path if folder is None else folder)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        raise UserError(f"--out {path}: {probe} is a file, not a directory; {allowed}")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UserError(f"--out {path}: {probe} is not writable; {allowed}")


def describe(out: str) -> str:
    """'DIR holds a run (...)' or 'DIR is not empty', for refusals."""
    steps = checkpoint_steps(out)
    has_cfg = os.path.exists(os.path.join(out, "config.yaml"))
    if not (has_cfg or steps):
        return f"{out} is not empty"
    ck = f"checkpoints up to episode {steps[-1]}" if steps else "no checkpoint"
    return f"{out} holds a run ({'config.yaml, ' if has_cfg else ''}{ck})"


def diverged(out: str) -> dict | None:
    """run_info.json's ``diverged`` record (agent, seed, episode) of a run that stopped
    on NaN/inf, or None."""
    try:
        with open(os.path.join(out, "run_info.json")) as fh:
            record = json.load(fh).get("diverged")
    except (OSError, ValueError, AttributeError):
        return None
    return record if isinstance(record, dict) else None


def _diverged_text(out: str, record: dict) -> str:
    return (f"{out} holds a run that stopped on NaN/inf in training (agent {record.get('agent')}, seed "
            f"{record.get('seed')}, episode {record.get('episode')}): continued with its config, it would diverge "
            "again")


def check_new(out: str) -> None:
    """A new run goes into a missing or empty directory."""
    check_writable(out)
    if os.path.isdir(out) and os.listdir(out):
        record = diverged(out)
        if record is not None:
            raise UserError(f"{_diverged_text(out, record)}; choose another --out for a new run")
        raise UserError(f"{describe(out)}; pass --resume to continue it, or choose another --out")


def check_resume(cfg: config.Config, out: str) -> tuple[config.Config, list[int]]:
    """A resume needs the directory's run, the same config (but for
    ``config.RESUME_ALLOWED``) and a checkpoint. Returns (its config, checkpoint steps)."""
    check_writable(out)
    if not os.path.isdir(out):
        raise UserError(f"--resume: {out} does not exist; allowed: a run directory with checkpoints")
    if not os.path.exists(os.path.join(out, "config.yaml")):
        raise UserError(f"--resume: {out} holds no run (no config.yaml); allowed: a run directory with checkpoints")
    record = diverged(out)
    if record is not None:
        raise UserError(f"--resume: {_diverged_text(out, record)}; allowed: a run that did not diverge (start a new "
                        "one with another config in another --out)")
    old = read_run_config(out)
    conflicts = config.resume_conflicts(old, cfg)
    if conflicts:
        raise UserError(f"--resume: the requested config differs from {out}/config.yaml in "
                        + "; ".join(conflicts) + f" (allowed to differ: {config.RESUME_ALLOWED})")
    steps = checkpoint_steps(out)
    if not steps:
        raise UserError(f"--resume: {out} has no checkpoint to resume from; delete it or choose another --out "
                        "to start again")
    return old, steps


def segments(out: str) -> list:
    """The run-info segments recorded in ``out/run_info.json`` ([] if none)."""
    try:
        with open(os.path.join(out, "run_info.json")) as fh:
            return list(json.load(fh).get("segments", []))
    except (OSError, ValueError, AttributeError):
        return []


def previous_devices(out: str) -> int | None:
    """How many devices the run in ``out`` used in its latest segment (None if unknown)."""
    segs = segments(out)
    return (len(segs[-1].get("devices", [])) or None) if segs else None


def check_checkpoint(run_dir: str, step: int) -> None:
    """``--checkpoint step`` needs that complete checkpoint in ``run_dir`` (and its config.yaml)."""
    if not os.path.exists(os.path.join(run_dir, "config.yaml")):
        raise UserError(f"--checkpoint {step}: {run_dir} holds no run (no config.yaml); allowed: a run directory")
    steps = checkpoint_steps(run_dir)
    if not steps:
        raise UserError(f"--checkpoint {step}: {run_dir} has no checkpoints; allowed: a run directory that "
                        "holds checkpoints")
    if step not in steps:
        raise UserError(f"--checkpoint {step}: {run_dir} has no checkpoint at episode {step}; allowed: "
                        f"{', '.join(map(str, steps))} (the checkpoints on disk, by episodes done)")
