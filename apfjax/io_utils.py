"""Atomic file writes and the metrics files of a run directory."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import tempfile

import numpy as np

from apfjax.metric_names import AGENTS, GREEDY as GREEDY_NAMES, NAMES as METRIC_NAMES, SEED_IDS, dtype as _dtype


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


def write_metrics(out_dir: str, agents, metrics: dict, episodes_done: int, csv_too: bool = True,
                  greedy: dict | None = None, *, seed_ids) -> None:
    """``metrics.npz`` (arrays (agents, seeds, episodes_done)) and, with ``csv_too``,
    ``metrics.csv`` (one row per agent, seed and episode, sorted by agent, seed and
    episode), both written atomically. ``seed_ids`` (seeds,): the seed id of each
    position on the seed axis (see ``apfjax.seeds``), saved as the ``seed_ids`` array and
    written in the CSV files' ``seed`` column. The whole CSV costs ~0.5 s for the full
    protocol, so the runner writes it so at the end; after every chunk it writes the
    npz and appends the chunk's rows (``append_metrics_csv``).

    ``greedy``: the greedy evaluation's arrays (``GREEDY_NAMES``, each (agents, seeds,
    goals)), saved into ``metrics.npz`` beside the others and, with ``csv_too``, as
    ``greedy.csv`` (one row per agent, seed and goal; removed when ``greedy`` is None);
    ``metrics.csv`` stays per episode."""
    arrays = {k: np.asarray(metrics[k][..., :episodes_done]).astype(_dtype(k)) for k in METRIC_NAMES}
    extra = {k: np.asarray(greedy[k]).astype(_dtype(k)) for k in GREEDY_NAMES} if greedy is not None else {}
    n_seeds = arrays[METRIC_NAMES[0]].shape[1]
    ids = np.asarray(seed_ids, np.int32)
    if ids.shape != (n_seeds,):
        raise ValueError(f"seed_ids has shape {ids.shape}; the metrics have {n_seeds} seeds")
    with atomic_path(os.path.join(out_dir, "metrics.npz")) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **{AGENTS: np.asarray(agents), SEED_IDS: ids}, **arrays, **extra)
    if not csv_too:
        return
    write_text(os.path.join(out_dir, "metrics.csv"), _csv(agents, ids, "episode", arrays, METRIC_NAMES))
    greedy_csv = os.path.join(out_dir, "greedy.csv")
    if extra:
        write_text(greedy_csv, _csv(agents, ids, "goal", extra, GREEDY_NAMES))
    elif os.path.exists(greedy_csv):  # of other policies than these metrics' final ones
        os.remove(greedy_csv)


def _csv(agents, seed_ids, last_axis: str, arrays: dict, names) -> str:
    """One row per agent, seed (its id) and index of the arrays' last axis (named ``last_axis``)."""
    n_agents, n_seeds, n_last = arrays[names[0]].shape
    order = ((a, s, e) for a in range(n_agents) for s in range(n_seeds) for e in range(n_last))
    return _csv_rows(agents, seed_ids, arrays, names, order, header=["agent", "seed", last_axis, *names])


def _csv_rows(agents, seed_ids, arrays: dict, names, order, header=None) -> str:
    """CSV text: ``header`` (if given), then one row per (agent, seed position, index) of
    ``order``, the seed written as its id (``seed_ids``)."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    if header is not None:
        writer.writerow(header)
    for a, s, e in order:
        writer.writerow([agents[a], int(seed_ids[s]), e, *(_fmt(arrays[k][a, s, e]) for k in names)])
    return buf.getvalue()


def append_metrics_csv(out_dir: str, agents, metrics: dict, start: int, stop: int, *, seed_ids) -> None:
    """Episodes [start, stop) of ``metrics`` (arrays (agents, seeds, >= stop)) as rows of
    ``metrics.csv`` while a run trains, episode after episode (each: every agent and
    seed, by its id in ``seed_ids``), so ``tail -f`` follows it. ``start == 0`` writes the
    file anew, atomically, with its header; otherwise the rows are appended (and
    flushed) to the file there."""
    arrays = {k: np.asarray(metrics[k][..., :stop]).astype(_dtype(k)) for k in METRIC_NAMES}
    n_agents, n_seeds = arrays[METRIC_NAMES[0]].shape[:2]
    order = ((a, s, e) for e in range(start, stop) for a in range(n_agents) for s in range(n_seeds))
    path = os.path.join(out_dir, "metrics.csv")
    if start == 0:
        write_text(path, _csv_rows(agents, seed_ids, arrays, METRIC_NAMES, order,
                                   header=["agent", "seed", "episode", *METRIC_NAMES]))
        return
    with open(path, "a", newline="") as fh:
        fh.write(_csv_rows(agents, seed_ids, arrays, METRIC_NAMES, order))


def _fmt(x) -> str:
    if isinstance(x, (np.bool_, bool)):
        return str(int(x))
    if isinstance(x, (np.floating, float)):
        return f"{float(x):.6g}"
    return str(x)


def load_metrics(out_dir: str) -> dict:
    with np.load(os.path.join(out_dir, "metrics.npz")) as data:
        return {k: data[k] for k in data.files}
