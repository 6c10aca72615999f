"""Host loop: chunks of jitted episodes, progress, checkpoints, metrics and resume.

A run directory holds one config's runs (agents × seeds): ``config.yaml``,
``command.txt``, ``checkpoints/``, ``metrics.npz``, ``metrics.csv`` and
``run_info.json`` (``apfjax.run_files``). ``prepare`` takes a directory checked for a
new run or a resume (``rundir.check``) and reads its newest readable checkpoint,
writing nothing; ``run_plans`` then trains one
or more prepared directories whose configs differ only in vmappable fields as a
single batch of runs (points × agents × seeds). After every chunk it checks for NaN
(a point that has one keeps the metrics of the episodes before it and stops the batch:
``TrainingDiverged``) and writes, per directory, a checkpoint, the metrics, the run info and
what shows the run live (the chunk's metrics.csv rows, TensorBoard scalars: ``live``); the first of
these writes is also the first write of the command, so a command stopped before it
leaves the disk as it was. Once the runs reach ``train.episodes`` (a fresh run, or a
resume that trains more chunks), one jitted call rolls out their final policies
greedily over fixed goals (``rollout.evaluate_agents``), and the last chunk's write
puts the results into ``metrics.npz`` (and ``greedy.csv``).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any, Callable, NamedTuple, Sequence

from apfjax import settings

settings.apply_before_jax()  # before JAX starts a backend (the CLI imports this module late)

import jax  # noqa: E402
import numpy as np  # noqa: E402

from apfjax import config, run_files  # noqa: E402
from apfjax.host import checkpoint, live, provenance, rundir, rundir_write  # noqa: E402
from apfjax.host.progress import Bar, SigintGuard, chunk_text, say as _say  # noqa: E402
from apfjax.host.rundir_write import finish_without_training  # noqa: E402,F401 (part of this module's API)
from apfjax.core import schedule  # noqa: E402
from apfjax.training import parallel, programs  # noqa: E402
from apfjax.errors import Interrupted, TrainingDiverged  # noqa: E402,F401 (TrainingDiverged: this module's API)
from apfjax.training.experiment import Layout, make_layout, run_inputs  # noqa: E402
from apfjax.training.train import EpisodeMetrics  # noqa: E402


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


def prepare(cfg: config.Config, found: rundir.RunDir, say: Callable[[str], None] = _say,
            tensorboard: str | None = None) -> Plan:
    """The plan for ``found`` (checked by ``rundir.check``, or ``check_new`` /
    ``check_resume``: a new run, or a resume with ``cfg``): for a resume, the newest
    readable checkpoint, read here. Writes nothing; raises ``UserError`` when no
    checkpoint can be read."""
    out = found.out
    if found.config is None:
        return Plan(cfg, out, tensorboard=tensorboard)
    steps = found.steps
    plan = Plan(cfg, out, old_config=found.config, segments=list(found.info.get("segments", [])),
                tensorboard=tensorboard)
    if steps[-1] >= cfg.train.episodes:  # finished: nothing to read or train
        plan.start = steps[-1]
        return plan
    n = plan.n_runs
    state_like = programs.state_like(cfg, n)
    metrics_like = lambda step: {k: jax.ShapeDtypeStruct((n, step), np.float32) for k in EpisodeMetrics._fields}
    step, state, metrics, progress = checkpoint.restore_newest(run_files.checkpoint_dir(out), state_like,
                                                               metrics_like, say)
    plan.start, plan.state, plan.metrics = step, state, metrics
    plan.segments = list(progress.get("segments", []))
    plan.stale = [s for s in steps if s > step]
    return plan


# ------------------------------------------------------------------------ training
def _first_nonfinite(finite: np.ndarray, layout: Layout) -> list:
    """Per point of ``layout``, the first (episode of the chunk, run) whose flag in
    ``finite`` (episodes, runs; padded runs after ``layout.n_runs``) is False, earliest
    episode first, then lowest run; None for a point whose runs are all finite."""
    finite = np.asarray(finite, bool)[:, :layout.n_runs]
    per = len(layout.agents) * layout.seeds
    out = []
    for p in range(len(layout.points)):
        bad = np.argwhere(~finite[:, p * per:(p + 1) * per])
        if bad.size == 0:
            out.append(None)
            continue
        e, r = bad[np.lexsort((bad[:, 1], bad[:, 0]))][0]
        out.append((int(e), p * per + int(r)))
    return out


class Loop(NamedTuple):
    """The training loop's inputs: the prepared directories and their batch layout,
    the device mesh (None: one device), the metrics arrays (padded runs, all
    episodes) filled as chunks come in, the Ctrl-C guard, the command line for
    command.txt and when the command started, whether to show progress, and an early
    stop for tests."""

    plans: list
    layout: Layout
    mesh: Any
    metrics: dict
    guard: SigintGuard
    argv: list
    started: float
    progress: bool
    stop_after_chunks: int | None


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
    started = provenance.launch_time()

    mesh = parallel.make_mesh(n_devices)
    n_runs = layout.n_runs
    n_padded = parallel.padded_size(n_runs, mesh)
    if n_padded != n_runs and progress:
        _say(f"{n_runs} runs over {parallel.n_devices(mesh)} devices: padding to {n_padded} "
             "with copies of the last run (their results are dropped)")
    metrics = {k: np.zeros((n_padded, total), np.float32) for k in EpisodeMetrics._fields}
    if start >= total:
        return [rundir_write.point_result(layout, metrics, p, start) for p in range(len(plans))]

    with SigintGuard() as guard:  # Ctrl-C from here on: see SigintGuard
        return _train_loop(Loop(plans, layout, mesh, metrics, guard, argv, started, progress, stop_after_chunks))


def _train_loop(loop: Loop):
    plans, layout, mesh, metrics, guard = loop.plans, loop.layout, loop.mesh, loop.metrics, loop.guard
    cfg0 = plans[0].cfg
    start, total, chunk = plans[0].start, cfg0.train.episodes, cfg0.train.chunk_episodes
    per_point, n_runs, n_padded = plans[0].n_runs, layout.n_runs, metrics["length"].shape[0]
    t_start, clock = time.time(), provenance.SegmentClock()
    init_fn, _ = programs.jitted(cfg0, chunk, mesh)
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
        return programs.jitted(cfg0, n, mesh)[1](state), n

    bar = Bar(total, done, loop.progress)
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
            diverged = _first_nonfinite(m["finite"], layout)
            if any(diverged):
                guard.saving = True  # Ctrl-C waits for what the stop writes
                raise _stop_diverged(loop, diverged, m, done, segment, managers)
            for k, v in m.items():
                metrics[k][:, done:done + n] = np.asarray(v, np.float32).T
            done += n
            chunks_run += 1
            stop = done >= total or (loop.stop_after_chunks is not None and chunks_run >= loop.stop_after_chunks)
            pending = None if stop else dispatch(state, done)
            segment.update(_segment_figures(layout, metrics, start, done, chunk, mesh, cfg0,
                                            loop_s=time.time() - t_start, first_chunk_s=first_chunk_s))
            greedy = None
            if done >= total:  # the final policies: their greedy evaluation goes with this save
                with clock.greedy_evaluation():
                    greedy = _greedy_points(layout, cfg0, state, mesh)
            segment.update(_times(clock))  # as the checkpoint records it: up to this save
            guard.saving = True
            host = jax.device_get(state)
            if not managers:
                managers = [rundir_write.first_write(p, loop.argv, loop.started) for p in plans]
                logs = [live.ChunkLog(p.out, p.cfg, p.tensorboard) for p in plans]
            points = rundir_write.point_arrays(layout, metrics)
            for i, (p, mngr) in enumerate(zip(plans, managers)):
                rundir_write.save_point(p, mngr, i, per_point, host, metrics, layout, points[i], done, segment,
                                        None if greedy is None else greedy[i])
                logs[i].chunk(points[i], done - n, done)
            guard.saving, guard.saved = False, done
            if guard.requested:
                raise Interrupted(done)
            bar.chunk(n, done, chunk_text(layout, {k: np.asarray(v)[:, :n_runs] for k, v in m.items()}))
    finally:
        bar.close()
        for log in logs:
            log.close()
    out_dirs = [p.out for p in plans]
    rundir_write.write_points(layout, out_dirs, metrics, done, greedy)  # with metrics.csv
    rundir_write.write_actors(layout, out_dirs, programs.program(cfg0), state, done)
    return [{**rundir_write.point_result(layout, metrics, p, done), **(greedy[p] if greedy else {})}
            for p in range(len(plans))]


def _stop_diverged(loop: Loop, diverged: list, m: dict, done: int, segment: dict, managers: list) -> TrainingDiverged:
    """A chunk went NaN/inf (``diverged``: ``_first_nonfinite``'s list): each point with
    such a run keeps, in its directory, the metrics of the episodes before its first bad
    one, config.yaml and command.txt, and ``diverged`` in run_info.json (a resume is
    refused: the same config diverges again). The other points stay as their last
    checkpoint left them. Returns the exception to raise, naming the batch's first bad run."""
    layout, metrics = loop.layout, loop.metrics
    for k, v in m.items():  # the chunk's episodes before a point's first bad one are finished ones
        metrics[k][:, done:done + len(v)] = np.asarray(v, np.float32).T
    said = None
    for i, (plan, first) in enumerate(zip(loop.plans, diverged)):
        if first is None:
            continue
        episode, run = first
        record = {"agent": layout.index(run)[1], "seed": layout.seed_id(run), "episode": done + episode}
        rundir_write.save_diverged(plan, managers[i] if managers else None, loop.argv, loop.started, i, layout,
                                   metrics, plan.segments + [dict(segment)], record)
        if said is None or episode < said[1]["episode"] - done:
            said = (plan.out, record)
    out, record = said
    keep = record["episode"]
    what = f"the metrics of episodes 0..{keep - 1}" if keep else "no episode's metrics (the first one diverged)"
    return TrainingDiverged(f"NaN/inf in training: agent {record['agent']}, seed {record['seed']}, episode {keep}; "
                            f"{out} keeps config.yaml, command.txt and {what}; a resume would diverge again: "
                            "change the config (e.g. lower learning rates) and start a new run", out)


def _times(clock: provenance.SegmentClock) -> dict:
    """A segment's times so far (see ``provenance.run_info``)."""
    seconds = clock.seconds()
    return {"seconds": seconds, "wall_s": sum(seconds.values()), "compile_s": seconds["compile"]}


def _segment_figures(layout, metrics, start, done, chunk, mesh, cfg0, *, loop_s, first_chunk_s) -> dict:
    """The segment's work so far, and its speed after the first chunk (``loop_s``: from
    the segment's start to its latest chunk's metrics)."""
    n_runs = layout.n_runs
    n_padded = metrics["length"].shape[0]
    # One loop step = every run's act, env step and update; an episode takes as many
    # as its longest run, so this counts the work done, not just the env steps taken.
    per_episode = metrics["length"][:n_runs].max(axis=0).astype(np.int64)
    later_steps = int(per_episode[min(start + chunk, done):done].sum())
    lengths = metrics["length"][:, start:done].astype(np.int64)
    shard = n_padded // parallel.n_devices(mesh)
    sub_sizes = schedule.sizes(shard, cfg0.train.compaction)
    computed = sum(int(schedule.rows_stepped(lengths[d:d + shard], sub_sizes).sum())
                   for d in range(0, n_padded, shard))
    return {
        "episodes": [start, done],
        "first_chunk_s_incl_compile": first_chunk_s,
        "loop_steps": int(per_episode[start:done].sum()),
        # RL steps the runs took, and run-steps computed (a masked run counts, one
        # outside a compacted sub-batch does not): their ratio is the work that is not wasted
        "run_steps_taken": int(lengths[:n_runs].sum()),
        "run_steps_computed": computed,
        "us_per_loop_step_after_first_chunk": (loop_s - first_chunk_s) / later_steps * 1e6 if later_steps else None,
    }


def _greedy_points(layout: Layout, cfg: config.Config, state, mesh) -> list[dict]:
    """Per point, the greedy evaluation of the batch's final agents (``rollout``):
    ``metric_names.GREEDY`` arrays (agents, seeds, goals); padded runs dropped. Each
    device evaluates its own runs with the single-device program, as it trained them."""
    from apfjax.policies import rollout

    shards = parallel.device_shards((state.agent, state.hp), mesh)
    success, distance = rollout.evaluate_shards(cfg, shards)
    return rundir_write.point_arrays(layout, {"greedy_success": success, "greedy_final_distance": distance})


def train_points(points: Sequence[config.Config], out_dirs: Sequence[str], *, resume: bool = False,
                 argv=None, tensorboard: Sequence[str | None] | None = None, **kwargs) -> list[dict]:
    """Check every directory (``rundir.check``) and read its checkpoint (``prepare``),
    then train them as one batch (``run_plans``); ``tensorboard``: per directory, where
    its event files go (None: none)."""
    if len(out_dirs) != len(points):
        raise ValueError("one output directory per point")
    tensorboard = list(tensorboard) if tensorboard is not None else [None] * len(points)
    found = [rundir.check(cfg, out, resume) for cfg, out in zip(points, out_dirs)]
    plans = [prepare(cfg, f, tensorboard=tb) for cfg, f, tb in zip(points, found, tensorboard)]
    if all(p.finished for p in plans):
        for p in plans:
            finish_without_training(p, sys.argv if argv is None else argv)
        return [run_files.read_metrics(p.out) for p in plans]
    return run_plans(plans, argv=argv, **kwargs)


def train(cfg: config.Config, out_dir: str, tensorboard: str | None = None, **kwargs) -> dict:
    """Train one config (agents × seeds) into ``out_dir`` (TensorBoard event files into
    ``tensorboard``, if given); see ``train_points``."""
    return train_points([cfg], [out_dir], tensorboard=[tensorboard], **kwargs)[0]
