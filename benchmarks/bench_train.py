"""Training loop throughput against a naive vmapped DDPG update, in one process.

    python benchmarks/bench_train.py [--config configs/paper.yaml] [--set KEY=VALUE ...]
        [--seeds N] [--episodes 3] [--devices N] [--repeats 3] [--replay RUN_DIR]
        [--profile] [--ab KEY=VALUE ...] [--compaction-costs F1,F2 ...]
        [--replay-sampling-ab] [--proxy-only] [--skip-naive] [--hlo PATH] [--json PATH]

Measurements, on the same device and under the same XLA flags:

1. The naive probe: a plain vmapped DDPG update of R runs (R = agents x seeds; batch
   ``agent.batch_size`` from a full replay of ``agent.buffer_size``, the config's nets,
   Adam, soft targets), no masking, inside ``lax.scan`` over 200 steps. Its cost per
   run-step is its time per step / R: the work a run-step needs at least.
2. Our training loop: one jitted chunk of ``--episodes`` episodes of all R runs (act,
   env step, shaping, replay write, DDPG update, and the APF update after each
   episode), over ``--devices`` devices. Each timed call starts from the same state,
   so every repeat does the same work; the fastest is kept. Reported per loop step
   (an episode lasts as long as its longest run) and per taken run-step (wall time /
   the run-steps the runs actually took, the ``run_steps_taken`` of ``run_info.json``).
   Its ratio to the naive probe's cost per run-step is the figure to beat: below 1x the
   loop costs less per useful step than a plain update of every run.
3. The projected protocol time: compile + ``train.episodes`` x the measured cost per
   episode. Early episodes are the longest, so this is an upper bound; ``--replay
   RUN_DIR`` projects from a finished run's episode lengths instead (its loop steps x
   the measured cost per loop step).
4. The CPU proxy (any device, one device): from the compiled chunk's optimised HLO,
   the top-level operations of the step loop's body by kind, the bytes they write,
   their copies (those shaped like a network parameter flagged), and the bytes of
   parameters and optimiser state a run-step must touch (``lib/hlo_stats.py``).
   ``--proxy-only`` compiles and reports this alone.

Options that time variants in the same process, their calls alternating round by round
so that a shared machine's load falls on them alike:
- ``--ab KEY=VALUE``: the loop with these overrides beside the base config;
- ``--replay-sampling-ab``: both values of ``agent.replay_sampling``, in the loop and
  in ``replay.sample`` alone (``lax.scan`` of ``vmap(replay.sample)`` over R full
  buffers), with the CPU time of the process beside the wall time;
- ``--compaction-costs F1,F2 ...``: for each ``train.compaction`` schedule, the compile
  time of its program and the loop's cost per step at each of its sub-batch sizes (the
  loop at that many runs), and with ``--replay`` the protocol time projected from the
  replayed episode lengths: compile + the sum over loop steps of the cost at the batch
  size in use. Early episodes have every run live, so timing a compacted chunk from
  the start would measure nothing of compaction.

The persistent compile cache is off here, so compile times are real compiles.
Writes ``benchmarks/results/train_<device>.json`` (``--json`` to choose) and prints a table.
"""

from __future__ import annotations

import argparse
import functools
import glob
import gzip
import hashlib
import os
import sys
import tempfile
import time
from collections import defaultdict
from typing import Callable, NamedTuple

from apfjax import config  # first: applies the XLA flags before JAX starts
from apfjax.host import provenance  # first: applies the XLA flags before JAX starts

import jax
import jax.numpy as jnp
import numpy as np

from apfjax import agents, io_utils, run_files
from apfjax.errors import UserError
from apfjax.core import replay, schedule
from apfjax.training import experiment, hparams, parallel
from apfjax.training.train import agent_spec, make_train

from lib import hlo_stats  # benchmarks/lib: support modules of these scripts

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
NAIVE_STEPS = 200


def naive_probe(cfg: config.Config, n_runs: int, obs_size: int, act_size: int, repeats: int) -> dict:
    """µs per step of ``vmap(agent.update)`` over ``n_runs`` runs, unmasked, in ``lax.scan``."""
    agent = agents.make(agent_spec(cfg), obs_size, act_size)
    hp = hparams.stack([cfg] * n_runs)
    cap, batch_size = cfg.agent.buffer_size, cfg.agent.batch_size

    def init(key, h):
        k_agent, k_data = jax.random.split(key)
        ks = jax.random.split(k_data, 4)
        rnd = lambda k, *shape: jax.random.normal(k, (cap, *shape))  # noqa: E731
        data = replay.Transition(rnd(ks[0], obs_size), jnp.tanh(rnd(ks[1], act_size)), rnd(ks[2]), rnd(ks[2]),
                                 rnd(ks[3], obs_size), jnp.zeros((cap,)))
        buf = replay.init(cap, obs_size, act_size)
        return agent.init(k_agent, h), buf._replace(rows=replay.pack(data), size=jnp.asarray(cap, jnp.int32))

    def run(states, bufs, key):
        def body(st, k):
            ks = jax.random.split(k, n_runs)
            batch = jax.vmap(lambda b, kk: replay.sample(b, kk, batch_size, obs_size))(bufs, ks)
            st, info = jax.vmap(agent.update)(st, batch, hp)
            return st, info["critic_loss"]

        with jax.default_matmul_precision(cfg.train.matmul_precision):
            return jax.lax.scan(body, states, jax.random.split(key, NAIVE_STEPS))

    states, bufs = jax.jit(jax.vmap(init))(jax.random.split(jax.random.PRNGKey(0), n_runs), hp)
    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(states, bufs, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(states, bufs, jax.random.PRNGKey(1)))  # warm-up
    times = []
    for i in range(max(repeats, 1)):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(states, bufs, jax.random.PRNGKey(i)))
        times.append(time.perf_counter() - t0)
    us = min(times) / NAIVE_STEPS * 1e6
    return {"runs": n_runs, "steps_per_call": NAIVE_STEPS, "us_per_step": us, "us_per_run_step": us / n_runs,
            "compile_s": compile_s, "call_s": times}


def digest(tree) -> str:
    """sha256 (16 hex digits) of every leaf's bytes: equal in two processes = bitwise equal results."""
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(tree):
        h.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    return h.hexdigest()[:16]


class Loop(NamedTuple):
    """One jitted chunk of every run, ready to call (``call()`` -> (state, metrics))."""

    cfg: config.Config
    n_runs: int
    n_pad: int
    mesh: object
    state: object
    call: Callable
    compile_s: float | None  # the chunk's own compile (one device); else in the first call
    hlo: str | None  # the compiled chunk's optimised HLO (one device)


def build_loop(cfg: config.Config, episodes: int, n_devices: int, run: bool = True) -> Loop:
    """Compile one chunk of ``episodes`` episodes of every run of ``cfg`` (``run=False``:
    compile only, the state abstract)."""
    cfg = cfg.replace(**{"train.episodes": episodes, "train.chunk_episodes": episodes})
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    mesh = parallel.make_mesh(n_devices)
    n_pad = parallel.padded_size(layout.n_runs, mesh)
    inputs = parallel.pad_runs(experiment.run_inputs(layout), n_pad)
    if not run:
        state = jax.eval_shape(program.init, *inputs)
    else:
        state = parallel.put(parallel.jit_init(program.init)(*inputs), mesh)
        jax.block_until_ready(state)
    compile_s = hlo = None
    if mesh is None:  # compile here, so that the compile time and the HLO are the chunk's own
        t0 = time.perf_counter()
        fn = jax.jit(functools.partial(program.run_chunk, n_episodes=episodes)).lower(state).compile()
        compile_s, hlo = time.perf_counter() - t0, fn.as_text()
    else:
        fn = parallel.jit_chunk(program.run_chunk, episodes, mesh)

    def call():
        new_state, m = fn(state)
        m = parallel.fetch_metrics(m)
        jax.block_until_ready(new_state)
        return new_state, m

    return Loop(cfg, layout.n_runs, n_pad, mesh, state, call, compile_s, hlo)


def time_rounds(calls: dict, rounds: int) -> dict:
    """{name: fn} -> {name: [(wall s, CPU s) per round]}: each fn called once per round, in turn."""
    out = {name: [] for name in calls}
    for _ in range(max(rounds, 1)):
        for name, fn in calls.items():
            w, c = time.perf_counter(), time.process_time()
            result = fn()
            jax.block_until_ready(result)
            out[name].append((time.perf_counter() - w, time.process_time() - c, result))
    return out


def loop_row(loop: Loop, first_s: float, timed: list, profile: bool) -> dict:
    """The figures of one loop from its first call's time and its timed calls [(wall, cpu, (state, m))]."""
    times = [w for w, _, _ in timed]
    after, m = timed[int(np.argmin(times))][2]
    digests = [digest(r[1]) for _, _, r in timed]
    wall = min(times)
    lengths = np.asarray(m.length).astype(np.int64).T  # (runs incl. padding, episodes)
    n_pad, episodes = loop.n_pad, lengths.shape[1]
    shard = n_pad // parallel.n_devices(loop.mesh)
    # each device loops until its own longest run ends; the slowest device sets the wall time
    loop_steps = max(int(lengths[d:d + shard].max(axis=0).sum()) for d in range(0, n_pad, shard))
    sub_sizes = schedule.sizes(shard, loop.cfg.train.compaction)
    computed = sum(int(schedule.rows_stepped(lengths[d:d + shard], sub_sizes).sum()) for d in range(0, n_pad, shard))
    taken = int(lengths[: loop.n_runs].sum())
    compile_s = loop.compile_s if loop.compile_s is not None else max(first_s - wall, 0.0)
    row = {
        "runs": loop.n_runs, "padded_runs": n_pad, "devices": parallel.n_devices(loop.mesh), "episodes": episodes,
        "loop_steps": loop_steps, "run_steps_taken": taken, "run_steps_computed": computed,
        "taken_fraction": taken / computed, "seconds": wall, "call_s": times,
        "cpu_s": [c for _, c, _ in timed],
        "first_call_s": first_s, "compile_s": compile_s,
        "us_per_loop_step": wall / loop_steps * 1e6, "us_per_taken_run_step": wall / taken * 1e6,
        "s_per_episode": wall / episodes,
        # sha256 of the final state and metrics: compare across processes for bitwise equality
        "results_digest": digest((after, m)),
        "repeats_identical": len(set(digests)) == 1,
    }
    if loop.hlo is not None:
        row["proxy"] = proxy(loop)
    if profile and jax.devices()[0].platform == "gpu":
        row["profile"] = profile_call(loop.call, loop_steps)
    return row


def run_loops(loops: dict, repeats: int, profile: bool) -> dict:
    """{name: Loop} -> {name: loop_row}: a first call of each, then ``repeats`` alternating rounds."""
    first = {}
    for name, loop in loops.items():
        t0 = time.perf_counter()
        loop.call()  # (compile, on several devices) + the first run
        first[name] = time.perf_counter() - t0
    timed = time_rounds({name: loop.call for name, loop in loops.items()}, repeats)
    return {name: loop_row(loop, first[name], timed[name], profile) for name, loop in loops.items()}


def state_bytes(agent_state) -> dict:
    """Bytes per run of the agent's state that every update reads and writes:
    parameters, targets and optimiser moments (the leaves of more than one number),
    and of its gradients (as many as the first moments: one per trained parameter);
    ``touched`` = 2 x (state + gradients): each read once and written once."""
    per_run = [(jax.tree_util.keystr(path), int(np.prod(x.shape[1:])) * x.dtype.itemsize)
               for path, x in jax.tree_util.tree_flatten_with_path(agent_state)[0]
               if np.issubdtype(x.dtype, np.floating) and np.prod(x.shape[1:]) > 1]
    state = sum(b for _, b in per_run)
    grads = sum(b for path, b in per_run if ".mu" in path)
    return {"state": state, "grads": grads, "touched": 2 * (state + grads)}


def proxy(loop: Loop) -> dict:
    """hlo_stats of the loop's step loop(s), with the bytes a run-step must touch."""
    agent_state = loop.state.agent
    param_shapes = {tuple(x.shape[1:]) for x in jax.tree.leaves(agent_state) if np.prod(x.shape[1:]) > 1}
    stats = hlo_stats.loop_stats(loop.hlo, param_shapes)
    shard = loop.n_pad // parallel.n_devices(loop.mesh)
    sizes = (shard,) + schedule.sizes(shard, loop.cfg.train.compaction)
    for level, size in zip(stats["levels"], sizes):
        level["batch"] = size
        level["bytes_written_per_run_step"] = level["bytes_written"] / size
    stats["bytes_per_run_step"] = state_bytes(agent_state)
    return stats


def profile_call(call, loop_steps: int) -> dict:
    """GPU kernel statistics of one ``call()``, per loop step: kernels, the time the
    GPU was busy (union of kernel intervals over all streams) and the top kernels."""
    from jax.profiler import ProfileData

    with tempfile.TemporaryDirectory() as d:
        jax.profiler.start_trace(d)
        t0 = time.perf_counter()
        call()
        wall = time.perf_counter() - t0
        jax.profiler.stop_trace()
        data = ProfileData.from_file(glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True)[0])
    per_name, spans = defaultdict(lambda: [0, 0.0]), []
    gpu_lines = [ln for pl in data.planes if pl.name.startswith("/device:GPU") for ln in pl.lines]
    kernel_lines = [ln for ln in gpu_lines if "Stream" in ln.name] or [
        ln for ln in gpu_lines if ln.name not in ("XLA Modules", "XLA Ops", "Steps", "Launch Stats")]
    for line in kernel_lines:
        for e in line.events:
            per_name[e.name][0] += 1
            per_name[e.name][1] += e.duration_ns
            spans.append((e.start_ns, e.start_ns + e.duration_ns))
    busy, end = 0.0, -1.0
    for s, e in sorted(spans):
        busy += max(e - max(s, end), 0.0)
        end = max(end, e)
    top = sorted(per_name.items(), key=lambda kv: -kv[1][1])[:20]
    return {"wall_us_per_loop_step": wall / loop_steps * 1e6,
            "kernels_per_loop_step": sum(v[0] for v in per_name.values()) / loop_steps,
            "gpu_busy_us_per_loop_step": busy / 1e3 / loop_steps,
            "top_kernels": [{"name": k[:100], "per_loop_step": v[0] / loop_steps,
                             "us_per_loop_step": v[1] / 1e3 / loop_steps} for k, v in top]}


def replay_lengths(replay_dir: str) -> np.ndarray:
    """(runs, episodes) episode lengths of a finished run directory; ``ConfigError`` in
    one line if its metrics.npz is missing or unreadable."""
    try:
        lengths = run_files.read_metrics(replay_dir, needed=("length",))["length"].astype(np.int64)
    except UserError as err:
        raise config.ConfigError(f"--replay {replay_dir}: {err}") from None
    return lengths.reshape(-1, lengths.shape[-1])


def project(cfg: config.Config, loop: dict, replay_dir: str | None, lengths: np.ndarray | None) -> dict:
    """Projected wall time of the config's full protocol (``train.episodes``), compile
    included; with the episode lengths ``lengths`` (runs, episodes) of ``replay_dir``,
    also from them."""
    out = {"episodes": cfg.train.episodes,
           "from_measured_episodes_s": loop["compile_s"] + cfg.train.episodes * loop["s_per_episode"]}
    if lengths is not None:
        loop_steps = int(lengths.max(axis=0).sum())
        out.update(replay_dir=replay_dir, replay_runs=lengths.shape[0], replay_episodes=lengths.shape[1],
                   replay_loop_steps=loop_steps, replay_taken_fraction=float(lengths.sum() / (loop_steps * lengths.shape[0])),
                   from_replay_s=loop["compile_s"] + loop_steps * loop["us_per_loop_step"] * 1e-6)
    return out


def compaction_costs(cfg: config.Config, base: dict, schedules: list, episodes: int, repeats: int,
                     lengths: np.ndarray | None) -> dict:
    """Per schedule: the compile time (and proxy) of its program, and with ``lengths``
    (runs, episodes: a replayed run's episode lengths) the protocol time projected from
    them (tiled to this run count when it is a multiple of theirs): compile + the sum
    over loop steps of the measured cost per loop step at the batch size in use. The
    cost at a sub-batch size s is the plain loop's at s runs (train.seeds = s / agents)."""
    n, n_agents = base["runs"], len(cfg.train.apf)
    per_size = {n: base["us_per_loop_step"]}
    sizes = sorted({s for sched in schedules for s in schedule.sizes(n, sched)}, reverse=True)
    loops = {}
    for size in sizes:
        if size % n_agents:
            print(f"compaction costs: sub-batch of {size} runs is not a multiple of {n_agents} agents: not timed")
            continue
        loops[size] = build_loop(cfg.replace(**{"train.seeds": size // n_agents, "train.compaction": ()}),
                                 episodes, 1)
    for size, row in run_loops(loops, repeats, False).items():
        per_size[size] = row["us_per_loop_step"]
    if lengths is not None and n % lengths.shape[0] == 0:
        lengths = np.tile(lengths, (n // lengths.shape[0], 1))
    elif lengths is not None:
        print(f"compaction costs: {n} runs is not a multiple of the replay's {lengths.shape[0]}: no projection")
        lengths = None
    out = {"us_per_loop_step_by_batch": {str(k): v for k, v in sorted(per_size.items(), reverse=True)},
           "schedules": []}
    full_s = None
    if lengths is not None:
        full = schedule.batch_sizes(lengths, ())
        full_s = base["compile_s"] + (full > 0).sum() * per_size[n] * 1e-6
        out["no_compaction_from_replay_s"] = full_s
    for sched in schedules:
        t0 = time.perf_counter()
        compiled = build_loop(cfg.replace(**{"train.compaction": tuple(sched)}), episodes, 1, run=False)
        entry = {"compaction": list(sched), "sub_batches": list(schedule.sizes(n, sched)),
                 "compile_s": compiled.compile_s, "build_s": time.perf_counter() - t0,
                 "proxy_ops_by_level": [lv["ops"] for lv in proxy(compiled)["levels"]]}
        subs = schedule.sizes(n, sched)
        if lengths is not None and all(s in per_size for s in subs):
            batch = schedule.batch_sizes(lengths, subs)
            step_s = sum(per_size[b] * int((batch == b).sum()) for b in per_size) * 1e-6
            entry.update(run_steps_computed_fraction=float(batch.sum() / full.sum()),
                         from_replay_s=compiled.compile_s + step_s)
        out["schedules"].append(entry)
    return out


def sampling_alone(cfg: config.Config, sampling: str, runs: int, obs: int, act: int, steps: int = 1000):
    """A call of ``lax.scan`` over ``steps`` steps of ``vmap(replay.sample)`` over ``runs``
    full buffers (the loop samples every run at every step), and its step count."""
    cap, batch = cfg.agent.buffer_size, cfg.agent.batch_size
    rows = jax.random.normal(jax.random.PRNGKey(0), (runs, cap, replay.row_width(obs, act)))
    bufs = replay.Replay(rows, jnp.zeros((runs,), jnp.int32), jnp.full((runs,), cap, jnp.int32))

    @jax.jit
    def scan(bufs, key):
        def body(acc, k):
            b = jax.vmap(lambda buf, kk: replay.sample(buf, kk, batch, obs, sampling))(bufs, jax.random.split(k, runs))
            return acc + b.reward.sum(), None  # consumes the batch, so it is computed
        return jax.lax.scan(body, jnp.zeros(()), jax.random.split(key, steps))[0]

    jax.block_until_ready(scan(bufs, jax.random.PRNGKey(1)))  # compile
    return (lambda: scan(bufs, jax.random.PRNGKey(2))), steps


def replay_sampling_ab(cfg: config.Config, episodes: int, rounds: int, obs: int, act: int, base: Loop) -> dict:
    """Both values of ``agent.replay_sampling``: ``replay.sample`` alone and the loop, per
    step, fastest wall and CPU time of ``rounds`` alternating calls. ``base``: the loop
    of ``cfg`` itself (one device, ``episodes``), which serves for its own sampling."""
    calls, steps = {}, {}
    for sampling in replay.SAMPLINGS:
        c = cfg.replace(**{"agent.replay_sampling": sampling})
        calls[("sample", sampling)], steps[("sample", sampling)] = sampling_alone(
            c, sampling, experiment.make_layout([c]).n_runs, obs, act)
        loop = base if sampling == cfg.agent.replay_sampling else build_loop(c, episodes, 1)
        _, m = loop.call()
        steps[("loop", sampling)] = int(np.asarray(m.length).max(axis=1).sum())
        calls[("loop", sampling)] = loop.call
    timed = time_rounds(calls, rounds)
    out = {}
    for (what, sampling), t in timed.items():
        n = steps[(what, sampling)]
        out.setdefault(what, {})[sampling] = {
            "us_per_step_wall": min(w for w, _, _ in t) / n * 1e6, "us_per_step_cpu": min(c for _, c, _ in t) / n * 1e6,
            "wall_us": [w / n * 1e6 for w, _, _ in t], "cpu_us": [c / n * 1e6 for _, c, _ in t], "steps_per_call": n}
    return out


def proxy_lines(name: str, row: dict) -> list:
    lines = []
    px = row.get("proxy")
    if not px:
        return lines
    b = px["bytes_per_run_step"]
    for lv in px["levels"]:
        kinds = ", ".join(f"{k} {v}" for k, v in list(lv["ops_by_kind"].items())[:6])
        lines.append(f"| {name}, batch {lv['batch']} | {lv['ops']} ({kinds}) | {lv['bytes_written_per_run_step'] / 1e6:,.2f} "
                     f"| {lv['copies']} / {lv['param_copies']} ({lv['param_copy_bytes'] / lv['batch'] / 1e6:,.2f} MB) "
                     f"| {b['touched'] / 1e6:,.2f} |")
    return lines


def table(res: dict) -> str:
    naive, loop, proj = res["naive"], res["loop"], res["projection"]
    lines = [f"{res['device']} x{loop['devices']}, {loop['runs']} runs, {res['config']} {' '.join(res['sets'])}",
             f"XLA_FLAGS: {res['xla_flags']}", "",
             "| what | µs per step | µs per run-step | ratio to naive | compile s |", "|---|---:|---:|---:|---:|"]
    if naive:
        lines.append(f"| naive vmapped DDPG update, {naive['runs']} runs, unmasked | {naive['us_per_step']:,.1f} "
                     f"| {naive['us_per_run_step']:,.2f} | 1.00x | {naive['compile_s']:.1f} |")
    rows = {"our loop": loop, **{f"our loop, {name}": r for name, r in res.get("ab", {}).items()}}
    for name, r in rows.items():
        ratio = f"{r['us_per_loop_step'] / naive['us_per_step']:.2f}x" if naive else ""
        lines.append(f"| {name}, per loop step ({r['loop_steps']} in {r['episodes']} episodes) "
                     f"| {r['us_per_loop_step']:,.1f} | {r['us_per_loop_step'] / r['runs']:,.2f} "
                     f"| {ratio} | {r['compile_s']:.1f} |")
        ratio = f"{r['us_per_taken_run_step'] / naive['us_per_run_step']:.2f}x" if naive else ""
        lines.append(f"| {name}, per taken run-step ({r['run_steps_taken']} taken, "
                     f"{100 * r['taken_fraction']:.0f}% of computed) | | {r['us_per_taken_run_step']:,.2f} "
                     f"| {ratio} | |")
    if proj:
        lines += ["", f"projected protocol ({proj['episodes']} episodes, compile included): "
                  f"{proj['from_measured_episodes_s']:,.0f} s from the measured episodes"]
        if "from_replay_s" in proj:
            lines.append(f"projected from the episode lengths of {proj['replay_dir']} ({proj['replay_runs']} runs, "
                         f"{proj['replay_episodes']} episodes, {proj['replay_loop_steps']:,} loop steps, "
                         f"{100 * proj['replay_taken_fraction']:.0f}% of run-steps taken): {proj['from_replay_s']:,.0f} s")
    cc = res.get("compaction_costs")
    if cc:
        costs = ", ".join(f"{b} runs {us:,.1f} µs" for b, us in cc["us_per_loop_step_by_batch"].items())
        lines += ["", f"loop cost per step by batch size: {costs}"]
        if "no_compaction_from_replay_s" in cc:
            lines.append(f"  no compaction, from the replay: {cc['no_compaction_from_replay_s']:,.0f} s")
        for e in cc["schedules"]:
            extra = (f", {100 * e['run_steps_computed_fraction']:.0f}% of run-steps computed, from the replay "
                     f"{e['from_replay_s']:,.0f} s" if "from_replay_s" in e else "")
            lines.append(f"  compaction {e['compaction']} (sub-batches {e['sub_batches']}): compile "
                         f"{e['compile_s']:.1f} s, ops per level {e['proxy_ops_by_level']}{extra}")
    proxy_rows = proxy_lines("base", loop) + [x for name, r in res.get("ab", {}).items() for x in proxy_lines(name, r)]
    if proxy_rows:
        lines += ["", "CPU proxy (step loop body of the compiled chunk; MB per run-step):",
                  "| loop | top-level ops per loop step | MB written per run-step | copies / of parameters "
                  "| MB of state + grads touched per run-step |", "|---|---|---:|---:|---:|", *proxy_rows]
    rs = res.get("replay_sampling")
    if rs:
        with_, without = replay.SAMPLINGS
        lines += ["", f"| replay_sampling | clock | {with_} µs | {without} µs | difference |", "|---|---|---:|---:|---:|"]
        for what, r in rs.items():
            for clock in ("wall", "cpu"):
                a, b = r[with_][f"us_per_step_{clock}"], r[without][f"us_per_step_{clock}"]
                lines.append(f"| {what}, per step | {clock} | {a:,.1f} | {b:,.1f} | {b - a:+,.1f} ({100 * (b / a - 1):+.1f}%) |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/paper.yaml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--seeds", type=int, help="seeds per agent (train.seeds): runs = agents x seeds")
    p.add_argument("--episodes", type=int, default=3, help="episodes in the timed chunk")
    p.add_argument("--devices", type=int, default=1, help="shard the runs over the first N devices")
    p.add_argument("--repeats", type=int, default=3, help="timed calls of each program; the fastest is kept")
    p.add_argument("--replay", metavar="RUN_DIR", help="also project from this finished run's episode lengths")
    p.add_argument("--profile", action="store_true", help="GPU only: kernel table of one chunk call")
    p.add_argument("--ab", action="append", default=[], metavar="KEY=VALUE",
                   help="also time the loop with these overrides (repeat for several in one variant), "
                        "alternating with the base")
    p.add_argument("--compaction-costs", nargs="+", default=[], metavar="F1,F2",
                   help="compile each train.compaction schedule and time the loop at its sub-batch sizes")
    p.add_argument("--replay-sampling-ab", action="store_true",
                   help="time both agent.replay_sampling values, in the loop and replay.sample alone")
    p.add_argument("--rounds", type=int, default=15, help="alternating rounds of --replay-sampling-ab")
    p.add_argument("--proxy-only", action="store_true", help="compile the chunk and report the CPU proxy only")
    p.add_argument("--skip-naive", action="store_true", help="leave out the naive probe")
    p.add_argument("--hlo", metavar="PATH", help="write the compiled chunk's optimised HLO text (gzip)")
    p.add_argument("--json", help="output file (default benchmarks/results/train_<device>.json)")
    args = p.parse_args(argv)
    from apfjax.analysis.work import parse_schedule

    try:
        overrides = config.parse_overrides(args.set)
        if args.seeds is not None:
            overrides["train.seeds"] = args.seeds
        cfg = config.load(args.config, overrides)
        ab = cfg.replace(**config.parse_overrides(args.ab)) if args.ab else None
        schedules = [parse_schedule(text) for text in args.compaction_costs]
        for sched in schedules:
            cfg.replace(**{"train.compaction": tuple(sched)})  # validates
        lengths = replay_lengths(args.replay) if args.replay else None  # read once, checked before compiling
        if not 1 <= args.devices <= len(jax.devices()):
            raise config.ConfigError(f"--devices {args.devices}: allowed 1..{len(jax.devices())}")
        if min(args.episodes, args.repeats, args.rounds) < 1:
            raise config.ConfigError("--episodes, --repeats and --rounds must be >= 1")
        if (args.proxy_only or args.hlo or schedules or args.replay_sampling_ab) and args.devices != 1:
            raise config.ConfigError("--proxy-only, --hlo, --compaction-costs and --replay-sampling-ab need --devices 1")
    except (config.ConfigError, argparse.ArgumentTypeError) as err:
        print(f"bench_train: {err}", file=sys.stderr)
        return 2
    jax.config.update("jax_enable_compilation_cache", False)

    res = {
        "device": provenance.device_label(), "config": args.config, "sets": args.set, "seeds": cfg.train.seeds,
        "precision": cfg.train.matmul_precision, "compaction": list(cfg.train.compaction),
        "adam_layout": cfg.train.adam_layout,
        "command": " ".join(["python", "benchmarks/bench_train.py", *(argv if argv is not None else sys.argv[1:])]),
        "source_digest": provenance.source_digest(), "jax": jax.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""), "naive": None, "projection": None,
    }
    base = build_loop(cfg, args.episodes, args.devices, run=not args.proxy_only)
    if args.hlo:
        with gzip.open(args.hlo, "wt") as fh:
            fh.write(base.hlo)
    env = make_train(cfg).env
    if args.proxy_only:
        res["loop"] = {"runs": base.n_runs, "devices": 1, "compile_s": base.compile_s, "proxy": proxy(base)}
        print(f"{res['device']}, {base.n_runs} runs, {args.config} {' '.join(args.set)}: compile {base.compile_s:.1f} s")
        print("\n".join(["| loop | top-level ops per loop step | MB written per run-step | copies / of parameters "
                         "| MB of state + grads touched per run-step |", "|---|---|---:|---:|---:|",
                         *proxy_lines("base", res["loop"])]))
    else:
        loops = {"base": base}
        if ab is not None:
            loops[" ".join(args.ab)] = build_loop(ab, args.episodes, args.devices)
        rows = run_loops(loops, args.repeats, args.profile)
        res["loop"] = loop = rows.pop("base")
        res["ab"] = rows
        if not args.skip_naive:
            res["naive"] = naive = naive_probe(cfg, loop["runs"], env.observation_size, env.action_size, args.repeats)
            res["ratio_loop_step_to_naive"] = loop["us_per_loop_step"] / naive["us_per_step"]
            res["ratio_taken_run_step_to_naive"] = loop["us_per_taken_run_step"] / naive["us_per_run_step"]
        res["projection"] = project(cfg, loop, args.replay, lengths)
        if schedules:
            res["compaction_costs"] = compaction_costs(cfg, loop, schedules, args.episodes, args.repeats, lengths)
        if args.replay_sampling_ab:
            res["replay_sampling"] = replay_sampling_ab(cfg, args.episodes, args.rounds,
                                                        env.observation_size, env.action_size, base)
        print(table(res))
        for name, r in {"base": loop, **rows}.items():
            for k in r.get("profile", {}).get("top_kernels", []):
                print(f"  {name}: {k['us_per_loop_step']:8.1f} µs {k['per_loop_step']:6.2f}x  {k['name']}")
    path = args.json or os.path.join(RESULTS, f"train_{provenance.device_slug(args.devices)}.json")
    io_utils.write_json(path, res)
    print(f"\nwritten: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
