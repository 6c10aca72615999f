"""Training loop throughput against a naive vmapped DDPG update, in one process.

    python benchmarks/bench_train.py [--config configs/paper.yaml] [--set KEY=VALUE ...]
        [--seeds N] [--episodes 3] [--devices N] [--repeats 3] [--replay RUN_DIR]
        [--profile] [--json PATH]

Three measurements, on the same device and under the same XLA flags:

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

The persistent compile cache is off here, so compile times are real compiles.
Writes ``benchmarks/results/train_<device>.json`` (``--json`` to choose) and prints a table.
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import os
import sys
import tempfile
import time
from collections import defaultdict

from apfjax import config  # first: applies the XLA flags before JAX starts
from apfjax.host import provenance  # first: applies the XLA flags before JAX starts

import jax
import jax.numpy as jnp
import numpy as np

from apfjax import agents, io_utils
from apfjax.core import compaction, replay
from apfjax.training import experiment, hparams, parallel
from apfjax.training.train import make_train

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")
NAIVE_STEPS = 200


def naive_probe(cfg: config.Config, n_runs: int, obs_size: int, act_size: int, repeats: int) -> dict:
    """µs per step of ``vmap(agent.update)`` over ``n_runs`` runs, unmasked, in ``lax.scan``."""
    agent = agents.make(cfg, obs_size, act_size)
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


def train_loop(cfg: config.Config, episodes: int, n_devices: int, repeats: int, profile: bool):
    """(row, program): one chunk of ``episodes`` episodes of every run, timed."""
    cfg = cfg.replace(**{"train.episodes": episodes, "train.chunk_episodes": episodes})
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    mesh = parallel.make_mesh(n_devices)
    n_pad = parallel.padded_size(layout.n_runs, mesh)
    state = parallel.put(parallel.jit_init(program.init)(*parallel.pad_runs(experiment.run_inputs(layout), n_pad)), mesh)
    jax.block_until_ready(state)
    chunk = parallel.jit_chunk(program.run_chunk, episodes, mesh)

    def call():
        new_state, m = chunk(state)
        m = parallel.fetch_metrics(m)
        jax.block_until_ready(new_state)
        return new_state, m

    t0 = time.perf_counter()
    _, m = call()  # compile + the first run
    first_s = time.perf_counter() - t0
    times, digests = [], []
    for _ in range(max(repeats, 1)):
        t0 = time.perf_counter()
        after, m = call()
        times.append(time.perf_counter() - t0)
        digests.append(digest(m))
    wall = min(times)
    lengths = np.asarray(m.length).astype(np.int64).T  # (runs incl. padding, episodes)
    shard = n_pad // parallel.n_devices(mesh)
    # each device loops until its own longest run ends; the slowest device sets the wall time
    loop_steps = max(int(lengths[d:d + shard].max(axis=0).sum()) for d in range(0, n_pad, shard))
    sub_sizes = compaction.sizes(shard, cfg.train.compaction)
    computed = sum(int(compaction.rows_stepped(lengths[d:d + shard], sub_sizes).sum()) for d in range(0, n_pad, shard))
    taken = int(lengths[: layout.n_runs].sum())
    row = {
        "runs": layout.n_runs, "padded_runs": n_pad, "devices": parallel.n_devices(mesh), "episodes": episodes,
        "loop_steps": loop_steps, "run_steps_taken": taken, "run_steps_computed": computed,
        "taken_fraction": taken / computed, "seconds": wall, "call_s": times,
        "first_call_s": first_s, "compile_s": max(first_s - wall, 0.0),
        "us_per_loop_step": wall / loop_steps * 1e6, "us_per_taken_run_step": wall / taken * 1e6,
        "s_per_episode": wall / episodes,
        # sha256 of the final state and metrics: compare across processes for bitwise equality
        "results_digest": digest((after, m)),
        "repeats_identical": len(set(digests)) == 1,
    }
    if profile and jax.devices()[0].platform == "gpu":
        row["profile"] = profile_call(call, loop_steps)
    return row, program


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


def project(cfg: config.Config, loop: dict, replay_dir: str | None) -> dict:
    """Projected wall time of the config's full protocol (``train.episodes``), compile included."""
    out = {"episodes": cfg.train.episodes,
           "from_measured_episodes_s": loop["compile_s"] + cfg.train.episodes * loop["s_per_episode"]}
    if replay_dir:
        lengths = io_utils.load_metrics(replay_dir)["length"].astype(np.int64)
        lengths = lengths.reshape(-1, lengths.shape[-1])  # (runs, episodes)
        loop_steps = int(lengths.max(axis=0).sum())
        out.update(replay_dir=replay_dir, replay_runs=lengths.shape[0], replay_episodes=lengths.shape[1],
                   replay_loop_steps=loop_steps, replay_taken_fraction=float(lengths.sum() / (loop_steps * lengths.shape[0])),
                   from_replay_s=loop["compile_s"] + loop_steps * loop["us_per_loop_step"] * 1e-6)
    return out


def table(res: dict) -> str:
    naive, loop, proj = res["naive"], res["loop"], res["projection"]
    lines = [f"{res['device']} x{loop['devices']}, {loop['runs']} runs, {res['config']} {' '.join(res['sets'])}",
             f"XLA_FLAGS: {res['xla_flags']}", "",
             "| what | µs per step | µs per run-step | ratio to naive | compile s |", "|---|---:|---:|---:|---:|",
             f"| naive vmapped DDPG update, {naive['runs']} runs, unmasked | {naive['us_per_step']:,.1f} "
             f"| {naive['us_per_run_step']:,.2f} | 1.00x | {naive['compile_s']:.1f} |",
             f"| our loop, per loop step ({loop['loop_steps']} in {loop['episodes']} episodes) "
             f"| {loop['us_per_loop_step']:,.1f} | {loop['us_per_loop_step'] / loop['runs']:,.2f} "
             f"| {res['ratio_loop_step_to_naive']:.2f}x | {loop['compile_s']:.1f} |",
             f"| our loop, per taken run-step ({loop['run_steps_taken']} taken, "
             f"{100 * loop['taken_fraction']:.0f}% of computed) | | {loop['us_per_taken_run_step']:,.2f} "
             f"| {res['ratio_taken_run_step_to_naive']:.2f}x | |", "",
             f"projected protocol ({proj['episodes']} episodes, compile included): "
             f"{proj['from_measured_episodes_s']:,.0f} s from the measured episodes"]
    if "from_replay_s" in proj:
        lines.append(f"projected from the episode lengths of {proj['replay_dir']} ({proj['replay_runs']} runs, "
                     f"{proj['replay_episodes']} episodes, {proj['replay_loop_steps']:,} loop steps, "
                     f"{100 * proj['replay_taken_fraction']:.0f}% of run-steps taken): {proj['from_replay_s']:,.0f} s")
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
    p.add_argument("--json", help="output file (default benchmarks/results/train_<device>.json)")
    args = p.parse_args(argv)
    try:
        overrides = config.parse_overrides(args.set)
        if args.seeds is not None:
            overrides["train.seeds"] = args.seeds
        cfg = config.load(args.config, overrides)
        if args.replay and not os.path.exists(os.path.join(args.replay, "metrics.npz")):
            raise config.ConfigError(f"--replay {args.replay}: no metrics.npz there")
        if not 1 <= args.devices <= len(jax.devices()):
            raise config.ConfigError(f"--devices {args.devices}: allowed 1..{len(jax.devices())}")
        if args.episodes < 1 or args.repeats < 1:
            raise config.ConfigError("--episodes and --repeats must be >= 1")
    except config.ConfigError as err:
        print(f"bench_train: {err}", file=sys.stderr)
        return 2
    jax.config.update("jax_enable_compilation_cache", False)

    loop, program = train_loop(cfg, args.episodes, args.devices, args.repeats, args.profile)
    naive = naive_probe(cfg, loop["runs"], program.env.observation_size, program.env.action_size, args.repeats)
    res = {
        "device": provenance.device_label(), "config": args.config, "sets": args.set, "seeds": cfg.train.seeds,
        "precision": cfg.train.matmul_precision, "compaction": list(cfg.train.compaction),
        "command": " ".join(["python", "benchmarks/bench_train.py", *(argv if argv is not None else sys.argv[1:])]),
        "source_digest": provenance.source_digest(), "jax": jax.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "naive": naive, "loop": loop,
        "ratio_loop_step_to_naive": loop["us_per_loop_step"] / naive["us_per_step"],
        "ratio_taken_run_step_to_naive": loop["us_per_taken_run_step"] / naive["us_per_run_step"],
    }
    res["projection"] = project(cfg, loop, args.replay)
    print(table(res))
    for k in res["loop"].get("profile", {}).get("top_kernels", []):
        print(f"  {k['us_per_loop_step']:8.1f} µs {k['per_loop_step']:6.2f}x  {k['name']}")
    path = args.json or os.path.join(RESULTS, f"train_{provenance.device_slug(args.devices)}.json")
    io_utils.write_json(path, res)
    print(f"\nwritten: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
