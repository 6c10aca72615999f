"""Atomic file writes and the metrics files of a run directory."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import tempfile

import numpy as np

from apfjax.metric_names import AGENTS, NAMES as METRIC_NAMES, dtype as _dtype


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    Readers never see a half-written file: the temporary file is in the same
    directory (same filesystem), where ``os.replace`` is atomic.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)  # mkstemp makes 0600; give the mode a plain open() would
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text(path: str, text: str) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)


def write_json(path: str, obj, **dumps_kwargs) -> None:
    """``obj`` as indented JSON, atomically (run info, comparisons, benchmark results)."""
    import json

    write_text(path, json.dumps(obj, indent=2, **dumps_kwargs))


def write_metrics(out_dir: str, agents, metrics: dict, episodes_done: int, csv_too: bool = True) -> None:
    """``metrics.npz`` (arrays (agents, seeds, episodes_done)) and, with ``csv_too``,
    ``metrics.csv`` (one row per agent, seed and episode), both written atomically.
    The CSV costs ~0.5 s for the full protocol, so the runner writes it once at the
    end and only the npz after every chunk."""
    arrays = {k: np.asarray(metrics[k][..., :episodes_done]).astype(_dtype(k)) for k in METRIC_NAMES}
    with atomic_path(os.path.join(out_dir, "metrics.npz")) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **{AGENTS: np.asarray(agents)}, **arrays)
    if not csv_too:
        return
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["agent", "seed", "episode", *METRIC_NAMES])
    n_agents, n_seeds = arrays["env_return"].shape[:2]
    for a in range(n_agents):
        for s in range(n_seeds):
            cols = [arrays[k][a, s] for k in METRIC_NAMES]
            for e in range(episodes_done):
                writer.writerow([agents[a], s, e, *(_fmt(c[e]) for c in cols)])
    write_text(os.path.join(out_dir, "metrics.csv"), buf.getvalue())


def _fmt(x) -> str:
    if isinstance(x, (np.bool_, bool)):
        return str(int(x))
    if isinstance(x, (np.floating, float)):
        return f"{float(x):.6g}"
    return str(x)


def load_metrics(out_dir: str) -> dict:
    with np.load(os.path.join(out_dir, "metrics.npz")) as data:
        return {k: data[k] for k in data.files}
