"""The checks a command makes of a run directory before it writes there (no JAX).

Each command checks its directory once: ``check_new`` for a new run, ``found_run`` and
``check_resume`` for a resume (``check`` does either), and hands the ``RunDir`` they
return on, so that nothing is read twice. The checks read only files and folder names
(``apfjax.run_files``), so a refused command stops before JAX starts.
"""

from __future__ import annotations

import dataclasses
import os

from apfjax import config, run_files
from apfjax.errors import UserError


@dataclasses.dataclass(frozen=True)
class RunDir:
    """A run directory as a command found it, before writing to it: its config
    (None: a new run), its complete checkpoints (episodes done, oldest first) and its
    run_info.json ({} for a new run)."""

    out: str
    config: config.Config | None = None
    steps: list = dataclasses.field(default_factory=list)
    info: dict = dataclasses.field(default_factory=dict)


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
    steps = run_files.checkpoint_steps(out)
    has_cfg = run_files.has(out, run_files.CONFIG)
    if not (has_cfg or steps):
        return f"{out} is not empty"
    ck = f"checkpoints up to episode {steps[-1]}" if steps else "no checkpoint"
    return f"{out} holds a run ({run_files.CONFIG + ', ' if has_cfg else ''}{ck})"


def _diverged_text(out: str, record: dict) -> str:
    return (f"{out} holds a run that stopped on NaN/inf in training (agent {record.get('agent')}, seed "
            f"{record.get('seed')}, episode {record.get('episode')}): continued with its config, it would diverge "
            "again")


def check_new(out: str) -> RunDir:
    """A new run goes into a missing or empty directory."""
    check_writable(out)
    if os.path.isdir(out) and os.listdir(out):
        record = run_files.read_run_info(out).get("diverged")
        if record is not None:
            raise UserError(f"{_diverged_text(out, record)}; choose another --out for a new run")
        raise UserError(f"{describe(out)}; pass --resume to continue it, or choose another --out")
    return RunDir(out)


def found_run(out: str) -> RunDir:
    """The run that ``--resume`` continues in ``out``: a directory with config.yaml that
    did not stop on NaN/inf. Reads its config.yaml and run_info.json, once."""
    check_writable(out)
    if not os.path.isdir(out):
        raise UserError(f"--resume: {out} does not exist; allowed: a run directory with checkpoints")
    if not run_files.has(out, run_files.CONFIG):
        raise UserError(f"--resume: {out} holds no run (no {run_files.CONFIG}); allowed: a run directory with "
                        "checkpoints")
    info = run_files.read_run_info(out)
    if info.get("diverged") is not None:
        raise UserError(f"--resume: {_diverged_text(out, info['diverged'])}; allowed: a run that did not diverge "
                        "(start a new one with another config in another --out)")
    return RunDir(out, run_files.read_config(out), run_files.checkpoint_steps(out), info)


def check_resume(cfg: config.Config, found: RunDir) -> None:
    """A resume of ``found`` (``found_run``) with ``cfg`` needs the same config (but for
    ``config.RESUME_ALLOWED``) and a checkpoint."""
    conflicts = config.resume_conflicts(found.config, cfg)
    if conflicts:
        raise UserError(f"--resume: the requested config differs from {run_files.path(found.out, run_files.CONFIG)} in "
                        + "; ".join(conflicts) + f" (allowed to differ: {config.RESUME_ALLOWED})")
    if not found.steps:
        raise UserError(f"--resume: {found.out} has no checkpoint to resume from; delete it or choose another --out "
                        "to start again")


def check(cfg: config.Config, out: str, resume: bool) -> RunDir:
    """``out`` checked for a new run of ``cfg`` (missing or empty) or for resuming it."""
    if not resume:
        return check_new(out)
    found = found_run(out)
    check_resume(cfg, found)
    return found


def devices_used(found: RunDir) -> int | None:
    """How many devices the run used in its latest segment (None if unknown)."""
    segments = found.info.get("segments") or []
    return (len(segments[-1].get("devices", [])) or None) if segments else None


def check_checkpoint(run_dir: str, step: int) -> None:
    """``--checkpoint step`` needs that complete checkpoint in ``run_dir`` (and its config.yaml)."""
    if not run_files.has(run_dir, run_files.CONFIG):
        raise UserError(f"--checkpoint {step}: {run_dir} holds no run (no {run_files.CONFIG}); allowed: a run "
                        "directory")
    steps = run_files.checkpoint_steps(run_dir)
    if not steps:
        raise UserError(f"--checkpoint {step}: {run_dir} has no checkpoints; allowed: a run directory that "
                        "holds checkpoints")
    if step not in steps:
        raise UserError(f"--checkpoint {step}: {run_dir} has no checkpoint at episode {step}; allowed: "
                        f"{', '.join(map(str, steps))} (the checkpoints on disk, by episodes done)")
