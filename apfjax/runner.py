"""Host loop: chunks of jitted episodes, progress, checkpoints, metrics and resume.

``train_points`` runs one or more configs that differ only in vmappable fields as a
single batch of runs (points × agents × seeds). After every chunk it checks for
NaN, checkpoints the whole state with orbax and rewrites each point's metrics, so an
interrupted run resumes (``resume=True``) to the numbers it would have reached.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from typing import Sequence

import jax
import numpy as np
import yaml

from apfjax import checkpoint, compaction, config, io_utils, parallel, settings
from apfjax.experiment import Layout, make_layout, run_inputs
from apfjax.train import EpisodeMetrics, make_train


class TrainingDiverged(RuntimeError):
    """A loss or return became NaN/inf."""


_COMPILED: dict = {}


def _programs(cfg: config.Config, n_episodes: int, mesh):
    """Jitted (init, chunk) for the static part of ``cfg``, reused across calls so
    repeated runs of one config (tests, sweeps, resumes) compile once."""
    key = (config.program_key(cfg), n_episodes, None if mesh is None else tuple(d.id for d in mesh.devices.flat))
    if key not in _COMPILED:
        train = make_train(cfg)
        _COMPILED[key] = (jax.jit(train.init), parallel.jit_chunk(train.run_chunk, n_episodes, mesh))
    return _COMPILED[key]


def _check_out_dir(out_dir: str, cfg: config.Config, resume: bool) -> None:
    path = os.path.join(out_dir, "config.yaml")
    if resume and os.path.exists(path):
        with open(path) as fh:
            existing = config.from_dict(yaml.safe_load(fh))
        if existing != cfg:
            raise config.ConfigError(
                f"--resume: {path} holds a different config; resume with the same config or use another --out"
            )
    os.makedirs(out_dir, exist_ok=True)
    io_utils.write_text(path, config.dump(cfg))


def _first_nonfinite(finite: np.ndarray, layout: Layout, episode0: int) -> str | None:
    bad = np.argwhere(~finite)
    if bad.size == 0:
        return None
    e, r = bad[np.lexsort((bad[:, 1], bad[:, 0]))][0]
    p, agent, seed = layout.index(int(r))
    where = f" (sweep point {p})" if len(layout.points) > 1 else ""
    return f"NaN/inf in training: agent {agent}, seed {seed}, episode {episode0 + int(e)}{where}"


def _progress_text(layout: Layout, chunk: dict) -> str:
    """Per agent: mean env return and success rate over the chunk's episodes."""
    parts = []
    for name in layout.agents:
        runs = [r for r in range(layout.n_runs) if layout.index(r)[1] == name]
        ret, succ = chunk["env_return"][:, runs].mean(), chunk["success"][:, runs].mean()
        parts.append(f"{name} R={ret:.1f} succ={100 * succ:.0f}%")
    return " | ".join(parts)


def train_points(
    points: Sequence[config.Config],
    out_dirs: Sequence[str],
    ckpt_dir: str,
    *,
    resume: bool = False,
    progress: bool = True,
    n_devices: int | None = None,
    stop_after_chunks: int | None = None,
) -> list[dict]:
    """Train every run of ``points`` in one batch; write each point's run directory.

    Returns, per point, its metrics dict with arrays (agents, seeds, episodes).
    ``stop_after_chunks`` ends early (as an interruption would), for tests.
    """
    layout = make_layout(points)
    if len(out_dirs) != len(points):
        raise ValueError("one output directory per point")
    cfg0 = points[0]
    total, chunk = cfg0.train.episodes, cfg0.train.chunk_episodes
    for cfg, out in zip(points, out_dirs):
        _check_out_dir(out, cfg, resume)

    mesh = parallel.make_mesh(n_devices)
    n_runs = layout.n_runs
    n_padded = parallel.padded_size(n_runs, mesh)
    if n_padded != n_runs and progress:
        print(
            f"[apfjax] {n_runs} runs over {parallel.n_devices(mesh)} devices: padding to {n_padded} "
            "with copies of the last run (their results are dropped)",
            file=sys.stderr,
        )

    init_fn, _ = _programs(cfg0, chunk, mesh)
    keys, hp, apf_on = parallel.pad_runs(run_inputs(layout), n_padded)
    state = parallel.put(init_fn(keys, hp, apf_on), mesh)
    metrics = {k: np.zeros((n_padded, total), np.float32) for k in EpisodeMetrics._fields}
    done = 0

    mngr = checkpoint.manager(ckpt_dir)
    if not resume and mngr.latest_step() is not None:
        raise FileExistsError(f"{ckpt_dir} already holds checkpoints; pass --resume or use another --out")
    if resume:
        restored = checkpoint.restore_latest(mngr, state, metrics)
        if restored is not None:
            state, metrics, info = restored
            metrics = {k: np.asarray(v) for k, v in metrics.items()}
            done = int(info["episodes_done"])

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=done, unit="ep", desc="episodes", file=sys.stderr, dynamic_ncols=True)
    t_start, chunks_run, compile_s, start_done = time.time(), 0, None, done

    def dispatch(state, done):
        n = min(chunk, total - done)
        return _programs(cfg0, n, mesh)[1](state), n

    # The next chunk is dispatched before the last one's checkpoint is written, so the
    # device computes while the host saves; a kill then loses at most the chunk in flight.
    pending = dispatch(state, done) if done < total else None
    while pending is not None:
        (state, m), n = pending
        m = parallel.fetch_metrics(m)._asdict()
        if chunks_run == 0:
            compile_s = time.time() - t_start
        message = _first_nonfinite(np.asarray(m["finite"]).astype(bool), layout, done)
        if message is not None:
            raise TrainingDiverged(message)
        for k, v in m.items():
            metrics[k][:, done:done + n] = np.asarray(v, np.float32).T
        done += n
        chunks_run += 1
        stop = done >= total or (stop_after_chunks is not None and chunks_run >= stop_after_chunks)
        pending = None if stop else dispatch(state, done)
        checkpoint.save(mngr, done, state, metrics, {"episodes_done": done, "n_runs": n_runs})
        _write_points(layout, out_dirs, metrics, done, csv_too=False)
        if bar is not None:
            bar.update(n)
            bar.set_postfix_str(_progress_text(layout, {k: np.asarray(v)[:, :n_runs] for k, v in m.items()}))
    if bar is not None:
        bar.close()
    _write_points(layout, out_dirs, metrics, done)
    _write_actors(layout, out_dirs, state, done)
    wall = time.time() - t_start
    # One loop step = every run's act, env step and update; an episode takes as many
    # as its longest run, so this counts the work done, not just the env steps taken.
    per_episode = metrics["length"][:n_runs].max(axis=0).astype(np.int64)
    first_end = min(start_done + chunk, done)
    later_steps = int(per_episode[first_end:done].sum())
    lengths = metrics["length"][:, start_done:done].astype(np.int64)
    shard = n_padded // parallel.n_devices(mesh)
    sub_sizes = compaction.sizes(shard, cfg0.train.compaction)
    rows = sum(int(compaction.rows_stepped(lengths[d:d + shard], sub_sizes).sum()) for d in range(0, n_padded, shard))
    info = {
        "wall_s": wall,
        "first_chunk_s_incl_compile": compile_s,
        "loop_steps": int(per_episode[start_done:done].sum()),
        # RL steps the runs took, and run-steps computed (a masked run counts, one
        # outside a compacted sub-batch does not): their ratio is the work that is not wasted
        "run_steps_taken": int(lengths[:n_runs].sum()),
        "run_steps_computed": rows,
        "us_per_loop_step_after_first_chunk": (
            (wall - compile_s) / later_steps * 1e6 if later_steps and compile_s is not None else None),
        "episodes_done": done,
        "runs": n_runs,
        "devices": [str(d) for d in (mesh.devices.flat if mesh is not None else jax.devices()[:1])],
        "backend": jax.default_backend(),
        "device_kind": settings.device_label(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "jax": jax.__version__,
        "python": platform.python_version(),
        "resumed": bool(resume),
    }
    for out in out_dirs:
        io_utils.write_json(os.path.join(out, "run_info.json"), info)
    return [
        {k: v[..., :done] for k, v in _point_arrays(layout, metrics)[p].items()}
        for p in range(len(points))
    ]


def _point_arrays(layout: Layout, metrics: dict) -> list[dict]:
    split = {k: layout.split(np.asarray(v)[: layout.n_runs]) for k, v in metrics.items()}
    return [{k: split[k][p] for k in split} for p in range(len(layout.points))]


def _write_points(layout: Layout, out_dirs, metrics: dict, done: int, csv_too: bool = True) -> None:
    for out, arrays in zip(out_dirs, _point_arrays(layout, metrics)):
        io_utils.write_metrics(out, layout.agents, arrays, done, csv_too=csv_too)


def _write_actors(layout: Layout, out_dirs, state, done: int) -> None:
    """Each point's final actors into OUT/actors.npz (small; see ``policy.py``)."""
    from apfjax import policy
    from apfjax.train import make_env

    env = make_env(layout.points[0])
    per_point = len(layout.agents) * layout.seeds
    for p, (cfg, out) in enumerate(zip(layout.points, out_dirs)):
        policy.write_from_state(out, cfg, layout.agents, layout.seeds, state.agent, p * per_point, done,
                                env.observation_size, env.action_size)


def train(cfg: config.Config, out_dir: str, **kwargs) -> dict:
    """Train one config (agents × seeds) into ``out_dir``; see ``train_points``."""
    return train_points([cfg], [out_dir], os.path.join(out_dir, "checkpoints"), **kwargs)[0]
