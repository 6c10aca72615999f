"""Host loop: chunks of jitted episodes, progress, checkpoints, metrics and resume.

A run directory holds one config's runs (agents × seeds): ``config.yaml``,
``command.txt``, ``checkpoints/``, ``metrics.npz``, ``metrics.csv`` and
``run_info.json``. ``prepare`` checks a directory for a new run or a resume and
reads its newest readable checkpoint, writing nothing; ``run_plans`` then trains one
or more prepared directories whose configs differ only in vmappable fields as a
single batch of runs (points × agents × seeds). After every chunk it checks for NaN
and writes, per directory, a checkpoint, the metrics, the run info and what shows the
run live (the chunk's metrics.csv rows, TensorBoard scalars: ``live``); the first of
these writes is also the first write of the command, so a command stopped before it
leaves the disk as it was. Once the runs reach ``train.episodes`` (a fresh run, or a
resume that trains more chunks), one jitted call rolls out their final policies
greedily over fixed goals (``rollout.evaluate_agents``), and the last chunk's write
puts the results into ``metrics.npz`` (and ``greedy.csv``).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from apfjax import settings

settings.apply_before_jax()  # before JAX starts a backend (the CLI imports this module late)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from apfjax import io_utils  # noqa: E402
from apfjax.host import checkpoint, live, provenance, rundir
from apfjax.core import compaction
from apfjax import config
from apfjax.training import parallel
from apfjax.errors import Interrupted  # noqa: E402
from apfjax.training.experiment import Layout, make_layout, run_inputs  # noqa: E402
from apfjax.training.train import EpisodeMetrics, make_train  # noqa: E402


class TrainingDiverged(RuntimeError):
    """A loss or return became NaN/inf."""


def _say(message: str) -> None:
    print(f"[apfjax] {message}", file=sys.stderr, flush=True)


_COMPILED: dict = {}


def _programs(cfg: config.Config, n_episodes: int, mesh):
    """Jitted (init, chunk) for the static part of ``cfg``, reused across calls so
    repeated runs of one config (tests, sweeps, resumes) compile once."""
    key = (config.program_key(cfg), n_episodes, None if mesh is None else tuple(d.id for d in mesh.devices.flat))
    if key not in _COMPILED:
        train = make_train(cfg)
        _COMPILED[key] = (parallel.jit_init(train.init), parallel.jit_chunk(train.run_chunk, n_episodes, mesh))
    return _COMPILED[key]


# ------------------------------------------------------------------------ checks
@dataclasses.dataclass
class Plan:
    """A run directory checked and ready to train: nothing written yet.

    ``start``: episodes done (0 for a new run); ``state``/``metrics``: the restored
    checkpoint's arrays, (runs, ...) and (runs, start); ``segments``: run info of the
    earlier segments; ``stale``: checkpoints newer than ``start`` (unreadable ones),
    replaced by this segment; ``old_config``: config.yaml as it was (None if new);
    ``tensorboard``: where its TensorBoard event files go (None: none)."""

    cfg: config.Config
    out: str
    start: int = 0
    state: Any = None
    metrics: dict | None = None
    segments: list = dataclasses.field(default_factory=list)
    stale: list = dataclasses.field(default_factory=list)
    old_config: config.Config | None = None
    tensorboard: str | None = None

    @property
    def finished(self) -> bool:
        return self.start >= self.cfg.train.episodes

    @property
    def n_runs(self) -> int:
        return len(self.cfg.agents) * self.cfg.train.seeds


def prepare(cfg: config.Config, out: str, resume: bool, say: Callable[[str], None] = _say,
            tensorboard: str | None = None) -> Plan:
    """Check ``out`` for a new run (``resume=False``: missing or empty) or for resuming
    (the same config but for report fields and a larger ``train.episodes``; at least
    one checkpoint), and read the newest readable checkpoint. Writes nothing; raises
    ``UserError`` naming what is wrong."""
    if not resume:
        rundir.check_new(out)
        return Plan(cfg, out, tensorboard=tensorboard)
    old, steps = rundir.check_resume(cfg, out)
    ckpt_dir = os.path.join(out, "checkpoints")
    plan = Plan(cfg, out, old_config=old, segments=rundir.segments(out), tensorboard=tensorboard)
    if steps[-1] >= cfg.train.episodes:  # finished: nothing to read or train
        plan.start = steps[-1]
        return plan
    n = plan.n_runs
    state_like = _state_like(cfg, n)
    metrics_like = lambda step: {k: jax.ShapeDtypeStruct((n, step), np.float32) for k in EpisodeMetrics._fields}
    step, state, metrics, progress = checkpoint.restore_newest(ckpt_dir, state_like, metrics_like, say)
    plan.start, plan.state, plan.metrics = step, state, metrics
    plan.segments = list(progress.get("segments", []))
    plan.stale = [s for s in steps if s > step]
    return plan


def _state_like(cfg: config.Config, n_runs: int):
    """ShapeDtypeStructs of the train state of ``n_runs`` runs of ``cfg`` (traces init only)."""
    layout = make_layout([cfg.replace(**{"train.seeds": n_runs // len(cfg.agents)})])
    init_fn, _ = _programs(cfg, cfg.train.chunk_episodes, None)
    return jax.eval_shape(init_fn, *run_inputs(layout))


# ------------------------------------------------------------------------ Ctrl-C
class _SigintGuard:
    """While active, Ctrl-C raises ``Interrupted`` at once, except during a save: then
    the save (checkpoint, metrics, run info) completes first."""

    def __init__(self):
        self.saving = False
        self.requested = False
        self.saved: int | None = None

    def __enter__(self):
        self.active = threading.current_thread() is threading.main_thread()
        if self.active:
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self.active:
            signal.signal(signal.SIGINT, self.previous)

    def _handler(self, signum, frame):
        if self.saving:
            self.requested = True
        else:
            raise Interrupted(self.saved)


# ------------------------------------------------------------------------ progress
class _Bar:
    """tqdm bar: says 'compiling' during the first chunk; ETA from later chunks only;
    the per-agent figures name the episodes they average."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.bar = None
        self.done_first = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="ep", file=sys.stderr, dynamic_ncols=True, mininterval=0,
                            desc="compiling + first chunk",
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} ep [{elapsed}{postfix}]")

    def chunk(self, n: int, done: int, text: str) -> None:
        if self.bar is None:
            return
        now = time.time()
        if self.done_first is None:
            self.done_first, self.t_first, eta = done, now, "ETA after the next chunk"
        else:
            rate = (done - self.done_first) / max(now - self.t_first, 1e-9)
            eta = f"ETA {_hms((self.bar.total - done) / rate)} ({rate:.2f} ep/s)"
        self.bar.set_description_str("training", refresh=False)
        self.bar.set_postfix_str(f"{eta} | last {n} ep: {text}", refresh=False)
        self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _progress_text(layout: Layout, chunk: dict) -> str:
    """Per agent: mean env return and success rate over the chunk's episodes."""
    parts = []
    for name in layout.agents:
        runs = [r for r in range(layout.n_runs) if layout.index(r)[1] == name]
        ret, succ = chunk["env_return"][:, runs].mean(), chunk["success"][:, runs].mean()
        parts.append(f"{name} R={ret:.1f} success={100 * succ:.0f}%")
    return " | ".join(parts)


def _first_nonfinite(finite: np.ndarray, layout: Layout, episode0: int) -> str | None:
    bad = np.argwhere(~finite)
    if bad.size == 0:
        return None
    e, r = bad[np.lexsort((bad[:, 1], bad[:, 0]))][0]
    p, agent, seed = layout.index(int(r))
    where = f" (sweep point {p})" if len(layout.points) > 1 else ""
    return f"NaN/inf in training: agent {agent}, seed {seed}, episode {episode0 + int(e)}{where}"


# ------------------------------------------------------------------------ training
def run_plans(
    plans: Sequence[Plan],
    *,
    argv: Sequence[str] | None = None,
    progress: bool = True,
    n_devices: int | None = None,
    stop_after_chunks: int | None = None,
) -> list[dict]:
    """Train prepared directories (same static config and progress) as one batch.

    Returns, per directory, its metrics dict with arrays (agents, seeds, episodes
    done), and the greedy evaluation's (agents, seeds, goals) once ``train.episodes``
    are done. ``argv`` goes into each ``command.txt``; ``stop_after_chunks`` ends early
    (as an interruption would), for tests."""
    plans = list(plans)
    layout = make_layout([p.cfg for p in plans])
    start = plans[0].start
    if any(p.start != start for p in plans):
        raise ValueError("directories trained in one batch must have done the same episodes")
    total = plans[0].cfg.train.episodes
    argv = list(sys.argv if argv is None else argv)

    mesh = parallel.make_mesh(n_devices)
    n_runs = layout.n_runs
    n_padded = parallel.padded_size(n_runs, mesh)
    if n_padded != n_runs and progress:
        _say(f"{n_runs} runs over {parallel.n_devices(mesh)} devices: padding to {n_padded} "
             "with copies of the last run (their results are dropped)")
    metrics = {k: np.zeros((n_padded, total), np.float32) for k in EpisodeMetrics._fields}
    if start >= total:
        return [_point_result(layout, metrics, p, start) for p in range(len(plans))]

    with _SigintGuard() as guard:  # Ctrl-C from here on: see _SigintGuard
        return _train_loop(plans, layout, mesh, metrics, guard, argv, progress, stop_after_chunks)


def _train_loop(plans, layout, mesh, metrics, guard, argv, progress, stop_after_chunks):
    cfg0 = plans[0].cfg
    start, total, chunk = plans[0].start, cfg0.train.episodes, cfg0.train.chunk_episodes
    per_point, n_runs, n_padded = plans[0].n_runs, layout.n_runs, metrics["length"].shape[0]
    t_start, clock0 = time.time(), provenance.CompileClock.seconds()
    init_fn, _ = _programs(cfg0, chunk, mesh)
    inputs = run_inputs(layout)
    rows = []
    if any(p.state is None for p in plans):
        fresh = jax.device_get(init_fn(*inputs))
    for i, p in enumerate(plans):
        if p.state is None:
            rows.append(jax.tree.map(lambda x: x[i * per_point:(i + 1) * per_point], fresh))
        else:
            rows.append(p.state)
            for k in metrics:
                metrics[k][i * per_point:(i + 1) * per_point, :start] = p.metrics[k]
    state = jax.tree.map(lambda *xs: np.concatenate(xs), *rows)
    state = parallel.put(jax.tree.map(jax.numpy.asarray, parallel.pad_runs(state, n_padded)), mesh)

    env = provenance.environment(mesh.devices.flat if mesh is not None else jax.devices()[:1])
    segment = {"episodes": [start, start], **env}
    managers: list = []
    logs: list = []
    done, chunks_run, first_chunk_s = start, 0, None

    def dispatch(state, done):
        n = min(chunk, total - done)
        return _programs(cfg0, n, mesh)[1](state), n

    bar = _Bar(total, done, progress)
    greedy = None
    try:
        # The next chunk is dispatched before the last one's checkpoint is written, so the
        # device computes while the host saves; a kill then loses at most the chunk in flight.
        pending = dispatch(state, done)
        while pending is not None:
            (state, m), n = pending
            m = parallel.fetch_metrics(m)._asdict()
            if chunks_run == 0:
                first_chunk_s = time.time() - t_start
            message = _first_nonfinite(np.asarray(m["finite"]).astype(bool), layout, done)
            if message is not None:
                raise TrainingDiverged(message)
            for k, v in m.items():
                metrics[k][:, done:done + n] = np.asarray(v, np.float32).T
            done += n
            chunks_run += 1
            stop = done >= total or (stop_after_chunks is not None and chunks_run >= stop_after_chunks)
            pending = None if stop else dispatch(state, done)
            segment.update(_segment_figures(layout, metrics, start, done, chunk, mesh, cfg0,
                                            wall=time.time() - t_start, first_chunk_s=first_chunk_s,
                                            compile_s=provenance.CompileClock.seconds() - clock0))
            greedy = None
            if done >= total:  # the final policies: their greedy evaluation goes with this save
                t_greedy = time.time()
                greedy = _greedy_points(layout, cfg0, state, mesh)
                segment["greedy_evaluation_s"] = time.time() - t_greedy
            guard.saving = True
            host = jax.device_get(state)
            if not managers:
                managers = [_first_write(p, argv) for p in plans]
                logs = [live.ChunkLog(p.out, p.cfg, p.tensorboard) for p in plans]
            points = _point_arrays(layout, metrics)
            for i, (p, mngr) in enumerate(zip(plans, managers)):
                _save_point(p, mngr, i, per_point, host, metrics, layout, done, segment,
                            None if greedy is None else greedy[i])
                logs[i].chunk(points[i], done, done - n)
            guard.saving, guard.saved = False, done
            if guard.requested:
                raise Interrupted(done)
            bar.chunk(n, done, _progress_text(layout, {k: np.asarray(v)[:, :n_runs] for k, v in m.items()}))
    finally:
        bar.close()
        for log in logs:
            log.close()
    _write_points(layout, [p.out for p in plans], metrics, done, greedy)  # with metrics.csv
    _write_actors(layout, [p.out for p in plans], state, done)
    return [{**_point_result(layout, metrics, p, done), **(greedy[p] if greedy else {})} for p in range(len(plans))]


def _segment_figures(layout, metrics, start, done, chunk, mesh, cfg0, *, wall, first_chunk_s, compile_s) -> dict:
    n_runs = layout.n_runs
    n_padded = metrics["length"].shape[0]
    # One loop step = every run's act, env step and update; an episode takes as many
    # as its longest run, so this counts the work done, not just the env steps taken.
    per_episode = metrics["length"][:n_runs].max(axis=0).astype(np.int64)
    later_steps = int(per_episode[min(start + chunk, done):done].sum())
    lengths = metrics["length"][:, start:done].astype(np.int64)
    shard = n_padded // parallel.n_devices(mesh)
    sub_sizes = compaction.sizes(shard, cfg0.train.compaction)
    computed = sum(int(compaction.rows_stepped(lengths[d:d + shard], sub_sizes).sum())
                   for d in range(0, n_padded, shard))
    return {
        "episodes": [start, done],
        "wall_s": wall,
        "compile_s": compile_s,
        "first_chunk_s_incl_compile": first_chunk_s,
        "loop_steps": int(per_episode[start:done].sum()),
        # RL steps the runs took, and run-steps computed (a masked run counts, one
        # outside a compacted sub-batch does not): their ratio is the work that is not wasted
        "run_steps_taken": int(lengths[:n_runs].sum()),
        "run_steps_computed": computed,
        "us_per_loop_step_after_first_chunk": (wall - first_chunk_s) / later_steps * 1e6 if later_steps else None,
    }


def _first_write(plan: Plan, argv) -> Any:
    """This command's first writes to a directory: config.yaml, command.txt, and the
    checkpoints newer than the restored one (unreadable) out of the way."""
    os.makedirs(plan.out, exist_ok=True)
    io_utils.write_text(os.path.join(plan.out, "config.yaml"), config.dump(plan.cfg))
    provenance.record_command(plan.out, argv)
    ckpt_dir = os.path.join(plan.out, "checkpoints")
    for step in plan.stale:
        shutil.rmtree(os.path.join(ckpt_dir, str(step)), ignore_errors=True)
    return checkpoint.manager(ckpt_dir, keep=plan.cfg.train.keep_checkpoints)


def _save_point(plan: Plan, mngr, i: int, per_point: int, host, metrics: dict, layout: Layout, done: int,
                segment: dict, greedy: dict | None) -> None:
    sl = slice(i * per_point, (i + 1) * per_point)
    segments = plan.segments + [dict(segment)]
    progress = {"episodes_done": done, "n_runs": per_point, "segments": segments}
    checkpoint.save(mngr, done, jax.tree.map(lambda x: x[sl], host), {k: v[sl, :done] for k, v in metrics.items()},
                    progress)
    arrays = {k: _point_arrays(layout, metrics)[i][k] for k in io_utils.METRIC_NAMES}
    io_utils.write_metrics(plan.out, layout.agents, arrays, done, csv_too=False, greedy=greedy)
    provenance.write_run_info(plan.out, segments, per_point, done)


def finish_without_training(plan: Plan, argv) -> None:
    """A resume with nothing to train: keep the run's files, take new report settings."""
    if plan.old_config != plan.cfg:
        io_utils.write_text(os.path.join(plan.out, "config.yaml"), config.dump(plan.cfg))
    provenance.record_command(plan.out, argv)


def _point_arrays(layout: Layout, metrics: dict) -> list[dict]:
    split = {k: layout.split(np.asarray(v)[: layout.n_runs]) for k, v in metrics.items()}
    return [{k: split[k][p] for k in split} for p in range(len(layout.points))]


def _point_result(layout: Layout, metrics: dict, p: int, done: int) -> dict:
    return {k: v[..., :done] for k, v in _point_arrays(layout, metrics)[p].items()}


def _write_points(layout: Layout, out_dirs, metrics: dict, done: int, greedy: list | None) -> None:
    for p, (out, arrays) in enumerate(zip(out_dirs, _point_arrays(layout, metrics))):
        io_utils.write_metrics(out, layout.agents, arrays, done, greedy=None if greedy is None else greedy[p])


def _greedy_points(layout: Layout, cfg: config.Config, state, mesh) -> list[dict]:
    """Per point, the greedy evaluation of the batch's final agents (``rollout``):
    ``metric_names.GREEDY`` arrays (agents, seeds, goals); padded runs dropped. Each
    device evaluates its own runs with the single-device program, as it trained them."""
    from apfjax.policies import rollout

    shards = parallel.device_shards((state.agent, state.hp), mesh)
    success, distance = rollout.evaluate_shards(cfg, shards)
    return _point_arrays(layout, {"greedy_success": success, "greedy_final_distance": distance})


def train_points(points: Sequence[config.Config], out_dirs: Sequence[str], *, resume: bool = False,
                 argv=None, tensorboard: Sequence[str | None] | None = None, **kwargs) -> list[dict]:
    """Check every directory (``prepare``), then train them as one batch (``run_plans``);
    ``tensorboard``: per directory, where its event files go (None: none)."""
    if len(out_dirs) != len(points):
        raise ValueError("one output directory per point")
    tensorboard = list(tensorboard) if tensorboard is not None else [None] * len(points)
    plans = [prepare(cfg, out, resume, tensorboard=tb) for cfg, out, tb in zip(points, out_dirs, tensorboard)]
    if all(p.finished for p in plans):
        for p in plans:
            finish_without_training(p, sys.argv if argv is None else argv)
        return [io_utils.load_metrics(p.out) for p in plans]
    return run_plans(plans, argv=argv, **kwargs)


def _write_actors(layout: Layout, out_dirs, state, done: int) -> None:
    """Each point's final actors into OUT/actors.npz (small; see ``policy.py``)."""
    from apfjax.policies import actors as policy
    from apfjax.training.train import make_env

    env = make_env(layout.points[0])
    per_point = len(layout.agents) * layout.seeds
    for p, (cfg, out) in enumerate(zip(layout.points, out_dirs)):
        policy.write_from_state(out, cfg, layout.agents, layout.seeds, state.agent, p * per_point, done,
                                env.observation_size, env.action_size)


def train(cfg: config.Config, out_dir: str, tensorboard: str | None = None, **kwargs) -> dict:
    """Train one config (agents × seeds) into ``out_dir`` (TensorBoard event files into
    ``tensorboard``, if given); see ``train_points``."""
    return train_points([cfg], [out_dir], tensorboard=[tensorboard], **kwargs)[0]
