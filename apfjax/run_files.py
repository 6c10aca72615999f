"""The files of a run directory: their names, and the one reader and one writer of each
file that several modules share. A format that one module keeps (the actors file, a
checkpoint's contents, the figures, the clips) is named here and read and written
there, at the path given here.

A run directory holds

  config.yaml     the run's config (a pooled directory's adds ``pooled_from``: its parts)
  command.txt     how to rerun it, then every command that wrote there (its text: ``host/provenance.py``)
  checkpoints/    one orbax checkpoint per episodes done (their contents: ``host/checkpoint.py``)
  metrics.npz     ``agents``, ``seed_ids`` and the per-episode arrays (agents, seeds, episodes), with the
                  greedy evaluation's (agents, seeds, goals) once training is done (``metric_names``)
  metrics.csv     one row per agent, seed and episode; greedy.csv, one per agent, seed and goal
  run_info.json   timings over the run's segments; ``notes`` (caveats every report repeats) and
                  ``diverged`` (where training stopped on NaN/inf) when it has them
  actors.npz      the final greedy actors (their layout: ``policies/actors.py``)
  stats.json, report.md, fig_*.png    the report (``analysis/report.py``; its figures: ``analysis/plots.py``)
  clips.json, clip_*.mp4              ``report --clips``: the clips and their record
  render_*.mp4    ``render``'s clips, when no ``--out`` names another file
  evaluate*.json  ``evaluate``'s statistics, one file per choice of policies, runs, goals and
                  episodes (``evaluation_path``), so that no evaluation replaces another

One error policy for every reader: a file that is missing where it is needed, or that
can't be read as what it should hold, raises ``UserError`` in one line naming it (the
command line exits with status 2). run_info.json and clips.json may be absent: they
read as empty. Every write is atomic (``io_utils.atomic_path``). Importing this module
loads no JAX.
"""

from __future__ import annotations

import csv
import io
import json
import os
import zipfile

import numpy as np
import yaml

from apfjax import config
from apfjax.errors import UserError
from apfjax.io_utils import atomic_path, write_json, write_text
from apfjax.metric_names import AGENTS, GREEDY as GREEDY_NAMES, NAMES as METRIC_NAMES, SEED_IDS, dtype as _dtype

CONFIG = "config.yaml"
COMMAND = "command.txt"
CHECKPOINTS = "checkpoints"
METRICS = "metrics.npz"
METRICS_CSV = "metrics.csv"
GREEDY_CSV = "greedy.csv"
RUN_INFO = "run_info.json"
ACTORS = "actors.npz"
STATS = "stats.json"
REPORT = "report.md"
CLIPS = "clips.json"
EVALUATION = "evaluate.json"  # the default evaluation's; others: evaluation_path


def path(run_dir: str, name: str) -> str:
    """Where file ``name`` (one of the names above) of ``run_dir`` is."""
    return os.path.join(run_dir, name)


def has(run_dir: str, name: str) -> bool:
    return os.path.exists(path(run_dir, name))


def _damaged(where: str, err: Exception, allowed: str) -> UserError:
    first = (str(err).strip().splitlines() or [""])[0][:120]
    return UserError(f"{where} can't be read ({type(err).__name__}: {first}); allowed: {allowed}")


def _read_text(where: str, allowed: str) -> str | None:
    """The text of file ``where`` (None when absent); an unreadable one is refused."""
    if not os.path.exists(where):
        return None
    try:
        with open(where) as fh:
            return fh.read()
    except (OSError, UnicodeDecodeError) as err:
        raise _damaged(where, err, allowed) from None


def _read_json(where: str, allowed: str):
    """The JSON document in file ``where`` (None when absent); an unreadable one is refused."""
    text = _read_text(where, allowed)
    if text is None:
        return None
    try:
        return json.loads(text)
    except ValueError as err:
        raise _damaged(where, err, allowed) from None


# ----------------------------------------------------------------------------- config.yaml
def read_config_mapping(run_dir: str, required: bool = True) -> dict:
    """config.yaml as written, ``pooled_from`` included ({} when absent and not
    ``required``)."""
    where = path(run_dir, CONFIG)
    if not os.path.exists(where):
        if not required:
            return {}
        raise UserError(f"{run_dir} holds no run (no {CONFIG}); allowed: a run directory written by apfjax")
    raw = config.read_yaml_file(where, "run config") or {}
    if not isinstance(raw, dict):
        raise UserError(f"{where} holds no mapping; allowed: a config.yaml written by apfjax")
    return raw


def config_of(raw: dict) -> config.Config:
    """The config of a config.yaml mapping (its ``pooled_from`` aside)."""
    return config.from_dict({k: v for k, v in raw.items() if k != "pooled_from"})


def read_config(run_dir: str) -> config.Config:
    """The config the run in ``run_dir`` was trained with."""
    return config_of(read_config_mapping(run_dir))


def write_config(run_dir: str, cfg: config.Config, pooled_from: list | None = None) -> None:
    """config.yaml of ``cfg``; with ``pooled_from`` (per part: its ``dir``, ``train.seed``
    and ``train.seeds``), that of a pooled directory, headed by a comment saying so."""
    if pooled_from is None:
        write_text(path(run_dir, CONFIG), config.dump(cfg))
        return
    head = (f"# {len(pooled_from)} run directories pooled, seeds concatenated in this order (pooled_from); "
            "train.seeds is their total\n")
    raw = {"pooled_from": list(pooled_from), **config.to_dict(cfg)}
    write_text(path(run_dir, CONFIG), head + yaml.safe_dump(raw, sort_keys=False))


# ----------------------------------------------------------------------------- command.txt
def read_command(run_dir: str) -> str | None:
    """command.txt's text (None: no command has written there yet)."""
    return _read_text(path(run_dir, COMMAND), "a command.txt written by apfjax")


def write_command(run_dir: str, text: str) -> None:
    write_text(path(run_dir, COMMAND), text)


# ----------------------------------------------------------------------------- run_info.json
def read_run_info(run_dir: str) -> dict:
    """run_info.json ({} when absent), its ``notes`` a list of strings, ``segments`` a
    list and ``diverged`` a mapping where it has them."""
    where = path(run_dir, RUN_INFO)
    allowed = "a run_info.json written by apfjax"
    info = _read_json(where, allowed)
    if info is None:
        return {}
    if not isinstance(info, dict):
        raise UserError(f"{where} holds no mapping; allowed: {allowed}")
    notes = info.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise UserError(f"{where}: 'notes' must be a list of strings")
    for key, kind in (("segments", list), ("diverged", dict)):
        if key in info and not isinstance(info[key], kind):
            raise UserError(f"{where}: {key!r} must be a {kind.__name__}; allowed: {allowed}")
    return info


def write_run_info(run_dir: str, info: dict) -> None:
    write_json(path(run_dir, RUN_INFO), info)


# ----------------------------------------------------------------------------- metrics.npz, .csv
def read_metrics(run_dir: str, needed: tuple = ("env_return",)) -> dict:
    """metrics.npz's arrays, checked: ``agents`` and the arrays ``needed`` there
    (``metric_names.NAMES`` for all of them), ``env_return`` shaped (agents, seeds,
    episodes), ``seed_ids`` (if there) one per seed."""
    where = path(run_dir, METRICS)
    if not os.path.isdir(run_dir):
        raise UserError(f"{run_dir} is not a directory; allowed: a run directory (with {METRICS})")
    if not os.path.exists(where):
        raise UserError(f"{where} not found; allowed: a run directory that has finished at least one chunk")
    allowed = f"a {METRICS} written by apfjax"
    try:
        with np.load(where, allow_pickle=False) as npz:
            metrics = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        raise _damaged(where, err, allowed) from None
    require_arrays(run_dir, metrics, (AGENTS, "env_return", *needed))
    shape = metrics["env_return"].shape
    if len(shape) != 3 or shape[0] != len(np.atleast_1d(metrics[AGENTS])):
        raise UserError(f"{where}: env_return has shape {shape}; allowed: (agents, seeds, episodes)")
    if SEED_IDS in metrics and metrics[SEED_IDS].shape != shape[1:2]:
        raise UserError(f"{where}: seed_ids has shape {metrics[SEED_IDS].shape}; allowed: ({shape[1]},), one id "
                        "per seed")
    return metrics


def require_arrays(run_dir: str, metrics: dict, names) -> None:
    """Refuse ``run_dir``'s metrics.npz arrays ``metrics`` unless they hold every array
    of ``names``."""
    missing = [k for k in names if k not in metrics]
    if missing:
        raise UserError(f"{path(run_dir, METRICS)} lacks the array {missing[0]!r}; allowed: a {METRICS} written by "
                        "apfjax")


def write_metrics_file(run_dir: str, arrays: dict, compressed: bool = False) -> None:
    """metrics.npz holding ``arrays`` as they are: ``agents``, ``seed_ids`` and the arrays
    with a seed axis second (a pooling's, a packed copy's)."""
    save = np.savez_compressed if compressed else np.savez
    with atomic_path(path(run_dir, METRICS)) as tmp, open(tmp, "wb") as fh:
        save(fh, **arrays)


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
    write_metrics_file(out_dir, {AGENTS: np.asarray(agents), SEED_IDS: ids, **arrays, **extra})
    if not csv_too:
        return
    write_text(path(out_dir, METRICS_CSV), _csv(agents, ids, "episode", arrays, METRIC_NAMES))
    greedy_csv = path(out_dir, GREEDY_CSV)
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
    where = path(out_dir, METRICS_CSV)
    if start == 0:
        write_text(where, _csv_rows(agents, seed_ids, arrays, METRIC_NAMES, order,
                                    header=["agent", "seed", "episode", *METRIC_NAMES]))
        return
    with open(where, "a", newline="") as fh:
        fh.write(_csv_rows(agents, seed_ids, arrays, METRIC_NAMES, order))


def _fmt(x) -> str:
    if isinstance(x, (np.bool_, bool)):
        return str(int(x))
    if isinstance(x, (np.floating, float)):
        return f"{float(x):.6g}"
    return str(x)


# ----------------------------------------------------------------------------- checkpoints/
def checkpoint_dir(run_dir: str) -> str:
    return path(run_dir, CHECKPOINTS)


def checkpoint_steps(run_dir: str) -> list[int]:
    """Episodes done at each complete checkpoint, oldest first (orbax names a finished
    step folder by its number; one being written carries a temporary suffix)."""
    folder = checkpoint_dir(run_dir)
    if not os.path.isdir(folder):
        return []
    return sorted(int(n) for n in os.listdir(folder) if n.isdigit() and os.path.isdir(os.path.join(folder, n)))


# ----------------------------------------------------------------------------- the report and its clips
def read_stats(run_dir: str) -> dict:
    """stats.json, the report's statistics."""
    where = path(run_dir, STATS)
    allowed = "a stats.json written by apfjax (report RUN_DIR writes it again)"
    stats = _read_json(where, allowed)
    if stats is None:
        raise UserError(f"{where} not found; allowed: {allowed}")
    return stats


def write_stats(out_dir: str, stats: dict) -> None:
    write_text(path(out_dir, STATS), json.dumps(stats, indent=2, allow_nan=False) + "\n")


def read_report(run_dir: str) -> str | None:
    """report.md's text (None: no report yet)."""
    return _read_text(path(run_dir, REPORT), "a report.md written by apfjax (report RUN_DIR writes it again)")


def write_report(out_dir: str, text: str) -> None:
    write_text(path(out_dir, REPORT), text)


def read_clips(run_dir: str) -> dict | None:
    """clips.json, the record of ``report --clips`` (None when absent)."""
    where = path(run_dir, CLIPS)
    record = _read_json(where, "a clips.json written by report --clips")
    if record is None:
        return None
    if not isinstance(record, dict) or not isinstance(record.get("clips"), list):
        raise UserError(f"{where} holds no list of clips; allowed: a clips.json written by report --clips")
    return record


def write_clips(run_dir: str, record: dict) -> None:
    write_json(path(run_dir, CLIPS), dict(record))


# ----------------------------------------------------------------------------- actors, evaluations, clips
def actors_path(run_dir: str) -> str:
    """Where the run's final greedy actors are (``policies/actors.py`` reads and writes them)."""
    return path(run_dir, ACTORS)


def evaluation_path(run_dir: str, checkpoint: int | None = None, *, agent: str | None = None,
                    seed: int | None = None, goals: str | None = None, episodes: int | None = None) -> str:
    """Where ``evaluate`` writes: ``evaluate.json`` for the final policies of every run,
    towards the run's own goals, with the default number of episodes; each choice that
    differs from those (given here, None otherwise) adds to the name, in this order:
    ``_checkpoint<K>``, ``_<agent>``, ``_seed<ID>``, ``_box-goals`` or ``_fixed-goal``,
    ``_<N>-episodes``. E.g. evaluate_checkpoint4_apf_ddpg_seed1_box-goals_200-episodes.json."""
    parts = [f"checkpoint{checkpoint}" if checkpoint is not None else None,
             agent,
             f"seed{seed}" if seed is not None else None,
             {"box": "box-goals", "fixed": "fixed-goal", None: None}[goals],
             f"{episodes}-episodes" if episodes is not None else None]
    stem, ext = os.path.splitext(EVALUATION)
    return path(run_dir, "_".join([stem, *(p for p in parts if p is not None)]) + ext)


def write_evaluation(run_dir: str, checkpoint: int | None, result: dict, **choices) -> str:
    """``evaluate``'s statistics into ``evaluation_path(run_dir, checkpoint, **choices)``;
    returns that path."""
    where = evaluation_path(run_dir, checkpoint, **choices)
    write_json(where, result)
    return where


def render_path(run_dir: str, agent: str, seed_id: int, tag: str = "") -> str:
    """Where ``render`` writes without ``--out``: render_AGENT_seedID[TAG].mp4."""
    return path(run_dir, f"render_{agent}_seed{seed_id}{tag}.mp4")


def clip_path(run_dir: str, agent: str, which: str) -> str:
    """A clip of ``report --clips`` (``which``: best or worst), recorded in clips.json."""
    return path(run_dir, f"clip_{agent}_{which}.mp4")
