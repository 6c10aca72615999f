"""Cost of ``agent.replay_sampling``: each value of it, alone and in the training loop, in one process.

    python benchmarks/bench_replay.py [--config configs/smoke.yaml] [--set KEY=VALUE ...]
        [--runs 4] [--steps 1000] [--episodes 10] [--rounds 15] [--no-loop] [--json PATH]

1. Sampling alone: ``lax.scan`` over ``--steps`` steps of ``vmap(replay.sample)`` over
   ``--runs`` full buffers of ``agent.buffer_size``, a batch of ``agent.batch_size``
   (the loop samples every run at every step, so this is its sampling cost per loop step).
2. The loop: one jitted chunk of ``--episodes`` episodes of all the config's runs, as
   ``bench_train.py`` times it, per loop step (an episode lasts as long as its longest run).

The variants' calls alternate for ``--rounds`` rounds, so a shared machine's load falls
on them alike. Per step: the fastest wall time, and the fastest CPU time (all threads
of this process; the steadier figure on a shared machine).
Writes ``benchmarks/results/replay_<device>.json`` (``--json`` to choose) and prints a table.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

from apfjax import config  # first: applies the XLA flags before JAX starts
from apfjax.host import provenance  # first: applies the XLA flags before JAX starts

import jax
import jax.numpy as jnp
import numpy as np

from apfjax import io_utils
from apfjax.training import experiment, parallel
from apfjax.core import replay
from apfjax.training.train import make_train

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def timed(fn):
    """fn() -> (wall s, CPU s) of one call, after it has run."""
    def call():
        w, c = time.perf_counter(), time.process_time()
        jax.block_until_ready(fn())
        return time.perf_counter() - w, time.process_time() - c
    return call


def sample_alone(cfg: config.Config, sampling: str, runs: int, steps: int, obs: int, act: int):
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
    return timed(lambda: scan(bufs, jax.random.PRNGKey(2))), steps


def loop_chunk(cfg: config.Config, episodes: int):
    cfg = cfg.replace(**{"train.episodes": episodes, "train.chunk_episodes": episodes})
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    mesh = parallel.make_mesh(1)
    n_pad = parallel.padded_size(layout.n_runs, mesh)
    state = parallel.put(jax.jit(program.init)(*parallel.pad_runs(experiment.run_inputs(layout), n_pad)), mesh)
    chunk = parallel.jit_chunk(program.run_chunk, episodes, mesh)
    _, m = chunk(state)  # compile
    lengths = np.asarray(parallel.fetch_metrics(m).length).astype(np.int64).T  # (runs, episodes)
    return timed(lambda: chunk(state)), int(lengths.max(axis=0).sum()), layout.n_runs


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/smoke.yaml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field")
    p.add_argument("--runs", type=int, default=4, help="buffers sampled at once in the sampling-alone probe")
    p.add_argument("--steps", type=int, default=1000, help="scan steps of the sampling-alone probe")
    p.add_argument("--episodes", type=int, default=10, help="episodes in the timed loop chunk")
    p.add_argument("--rounds", type=int, default=15, help="alternating timed calls of each variant")
    p.add_argument("--no-loop", action="store_true", help="time the sampling alone only")
    p.add_argument("--json", help="output file (default benchmarks/results/replay_<device>.json)")
    args = p.parse_args(argv)
    try:
        overrides = config.parse_overrides(args.set)
        if "agent.replay_sampling" in overrides:
            raise config.ConfigError("--set agent.replay_sampling: not here, both values are timed")
        cfg = config.load(args.config, overrides)
        if min(args.runs, args.steps, args.episodes, args.rounds) < 1:
            raise config.ConfigError("--runs, --steps, --episodes and --rounds must be >= 1")
    except config.ConfigError as err:
        print(f"bench_replay: {err}", file=sys.stderr)
        return 2
    jax.config.update("jax_enable_compilation_cache", False)

    env = make_train(cfg).env
    variants, loop_runs = {}, None
    for sampling in replay.SAMPLINGS:
        c = cfg.replace(**{"agent.replay_sampling": sampling})
        variants[("sample", sampling)] = sample_alone(c, sampling, args.runs, args.steps,
                                                      env.observation_size, env.action_size)
        if not args.no_loop:
            call, loop_steps, loop_runs = loop_chunk(c, args.episodes)
            variants[("loop", sampling)] = (call, loop_steps)
    walls = {v: [] for v in variants}
    cpus = {v: [] for v in variants}
    for _ in range(args.rounds):
        for v, (call, steps) in variants.items():
            w, c = call()
            walls[v].append(w / steps * 1e6)
            cpus[v].append(c / steps * 1e6)

    rows = {}
    for what in ("sample", "loop"):
        if (what, replay.SAMPLINGS[0]) not in variants:
            continue
        rows[what] = {s: {"us_per_step_wall": min(walls[(what, s)]), "us_per_step_cpu": min(cpus[(what, s)]),
                          "wall_us": walls[(what, s)], "cpu_us": cpus[(what, s)],
                          "steps_per_call": variants[(what, s)][1]}
                      for s in replay.SAMPLINGS}
    res = {
        "device": provenance.device_label(), "config": args.config, "sets": args.set,
        "batch_size": cfg.agent.batch_size, "buffer_size": cfg.agent.buffer_size,
        "sample_runs": args.runs, "loop_runs": loop_runs, "rounds": args.rounds,
        "command": " ".join(["python", "benchmarks/bench_replay.py", *(argv if argv is not None else sys.argv[1:])]),
        "source_digest": provenance.source_digest(), "jax": jax.__version__,
        "xla_flags": os.environ.get("XLA_FLAGS", ""), **rows,
    }
    with_, without = replay.SAMPLINGS
    label = {"sample": f"replay.sample alone, {args.runs} runs, per step",
             "loop": f"our loop, {loop_runs} runs, per loop step"}
    lines = [f"{res['device']}, {args.config} {' '.join(args.set)}: batch {cfg.agent.batch_size} "
             f"from {cfg.agent.buffer_size}; fastest of {args.rounds} alternating calls", "",
             f"| what | clock | {with_} µs | {without} µs | difference |", "|---|---|---:|---:|---:|"]
    for what, r in rows.items():
        for clock in ("wall", "cpu"):
            a, b = r[with_][f"us_per_step_{clock}"], r[without][f"us_per_step_{clock}"]
            diff = f"{b - a:+,.1f} ({100 * (b / a - 1):+.1f}%)"
            lines.append(f"| {label[what]} | {clock} | {a:,.1f} | {b:,.1f} | {diff} |")
    print("\n".join(lines))
    path = args.json or os.path.join(RESULTS, f"replay_{provenance.device_slug(1)}.json")
    io_utils.write_json(path, res)
    print(f"\nwritten: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
