"""Training throughput: all runs (agents × seeds) of a config in one jitted chunk.

    python benchmarks/bench_train.py [--config configs/paper.yaml] [--episodes 3]
        [--precisions highest tensorfloat32] [--naive] [--json PATH]

For each matmul precision it compiles one chunk of ``--episodes`` episodes, runs it
twice, and reports the time per RL step (one loop iteration = every run's act, env
step, shaping, replay write and DDPG update), the compile time, and a projection of
the full protocol (episodes × max_steps iterations, early episodes last longest).

``--naive`` also times the probe the brief quotes: a plain vmapped DDPG update
(batch 64, same networks, Adam, soft targets, 10k replay) inside ``lax.scan``, on
the same device, as the baseline to compare against.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import envs  # noqa: E402,F401
from apfjax import settings  # noqa: E402

settings.apply_before_jax()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from apfjax import agents, config, experiment, hparams, io_utils, replay  # noqa: E402
from apfjax.train import make_train  # noqa: E402


def _compile_chunk(cfg: config.Config, episodes: int):
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    state = jax.jit(program.init)(*experiment.run_inputs(layout))
    chunk = jax.jit(lambda s: program.run_chunk(s, episodes))
    t0 = time.perf_counter()
    compiled = chunk.lower(state).compile()
    return layout, state, compiled, time.perf_counter() - t0


def check_reproducible(cfg: config.Config, episodes: int, precision: str) -> dict:
    """Bitwise checks on this device: the same chunk twice from the same state, and
    the first half of the seeds run alone (a different batch shape) against the
    same seeds inside the full batch."""
    cfg = cfg.replace(**{"train.matmul_precision": precision, "train.episodes": episodes,
                         "train.chunk_episodes": episodes})
    layout, state, compiled, _ = _compile_chunk(cfg, episodes)
    a = np.asarray(compiled(state)[1].env_return)
    b = np.asarray(compiled(state)[1].env_return)
    half = max(1, cfg.train.seeds // 2)
    small = cfg.replace(**{"train.seeds": half})
    _, s_state, s_compiled, _ = _compile_chunk(small, episodes)
    c = np.asarray(s_compiled(s_state)[1].env_return)  # (E, A * half)
    full = a.reshape(episodes, len(layout.agents), cfg.train.seeds)[:, :, :half]
    return {"kind": "reproducibility", "device": settings.device_label(), "precision": precision,
            "same_state_twice_identical": bool(np.array_equal(a, b)),
            "half_batch_identical": bool(np.array_equal(full.reshape(episodes, -1), c)),
            "half_batch_max_abs_diff": float(np.abs(full.reshape(episodes, -1) - c).max()),
            "runs": layout.n_runs, "us_per_step": float("nan"), "compile_s": float("nan")}


def bench_chunk(cfg: config.Config, episodes: int, precision: str, repeats: int) -> dict:
    cfg = cfg.replace(**{"train.matmul_precision": precision, "train.episodes": episodes,
                         "train.chunk_episodes": episodes})
    layout, state, compiled, compile_s = _compile_chunk(cfg, episodes)
    times, iters = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        new_state, m = compiled(state)
        jax.block_until_ready((new_state, m))
        times.append(time.perf_counter() - t0)
        lengths = np.asarray(m.length)  # (episodes, runs)
        iters.append(int(lengths.max(axis=1).sum()))
        state = new_state
    best = int(np.argmin(times))
    step_us = times[best] / iters[best] * 1e6
    horizon = cfg.env.max_steps + int(cfg.env.time_limit_quirk)
    full_iters = 2000 * horizon
    return {
        "kind": "train_chunk", "device": settings.device_label(), "precision": precision, "runs": layout.n_runs,
        "episodes": episodes, "loop_iterations": iters[best], "seconds": times[best],
        "us_per_step": step_us, "compile_s": compile_s,
        "projected_full_protocol_s": step_us * 1e-6 * full_iters,
        "env_steps_per_s": float(np.asarray(m.length).sum() / times[best]),
    }


def bench_naive(cfg: config.Config, n_runs: int, precision: str, steps: int = 200, masked: bool = False) -> dict:
    """The plain vmapped DDPG update of the brief's probe, timed the same way. With
    ``masked`` the learn mask is traced, as in training, so XLA cannot fold the select."""
    obs_size, act_size = (6 if cfg.env.observation == "paper" else 9), 3
    agent = agents.make(cfg, obs_size, act_size)
    hp = hparams.stack([cfg] * n_runs)
    keys = jax.random.split(jax.random.PRNGKey(0), n_runs)
    cap = cfg.agent.buffer_size

    def init(key, h):
        k1, k2 = jax.random.split(key)
        buf = replay.init(cap, obs_size, act_size)
        rnd = lambda k, *s: jax.random.normal(k, (cap, *s))  # noqa: E731
        ks = jax.random.split(k2, 4)
        data = replay.Transition(rnd(ks[0], obs_size), jnp.tanh(rnd(ks[1], act_size)), rnd(ks[2]), rnd(ks[2]),
                                 rnd(ks[3], obs_size), jnp.zeros((cap,)))
        return agent.init(k1, h), buf._replace(rows=replay.pack(data), size=jnp.asarray(cap, jnp.int32))

    def run(states, bufs, key):
        def body(carry, k):
            st = carry
            ks = jax.random.split(k, n_runs)
            batch = jax.vmap(lambda b, kk: replay.sample(b, kk, cfg.agent.batch_size, obs_size))(bufs, ks)
            if masked:
                st, info = jax.vmap(agent.update)(st, batch, hp, bufs.size >= cfg.agent.batch_size)
            else:
                st, info = jax.vmap(agent.update)(st, batch, hp)
            return st, info["critic_loss"]
        with jax.default_matmul_precision(precision):
            return jax.lax.scan(body, states, jax.random.split(key, steps))

    states, bufs = jax.jit(jax.vmap(init))(keys, hp)
    f = jax.jit(run)
    t0 = time.perf_counter()
    compiled = f.lower(states, bufs, jax.random.PRNGKey(1)).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(3):
        t0 = time.perf_counter()
        out = compiled(states, bufs, jax.random.PRNGKey(i))
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    return {"kind": "naive_ddpg_update", "device": settings.device_label(), "precision": precision, "runs": n_runs,
            "us_per_step": min(times) / steps * 1e6, "compile_s": compile_s}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/paper.yaml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--episodes", type=int, default=3)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--precisions", nargs="+", default=None, help="default: the config's train.matmul_precision")
    p.add_argument("--naive", action="store_true")
    p.add_argument("--no-train", action="store_true")
    p.add_argument("--check", action="store_true", help="bitwise reproducibility checks (first precision)")
    p.add_argument("--json")
    args = p.parse_args(argv)
    cfg = config.load(args.config, config.parse_overrides(args.set))
    n_runs = len(cfg.agents) * cfg.train.seeds
    precisions = args.precisions or [cfg.train.matmul_precision]
    rows = []
    for precision in precisions:
        if args.naive:
            rows.append(bench_naive(cfg, n_runs, precision))
            print(json.dumps(rows[-1]), flush=True)
        if not args.no_train:
            rows.append(bench_chunk(cfg, args.episodes, precision, args.repeats))
            print(json.dumps(rows[-1]), flush=True)
    if args.check:
        rows.append(check_reproducible(cfg, args.episodes, precisions[0]))
        print(json.dumps(rows[-1]), flush=True)
    flags = os.environ.get("XLA_FLAGS", "")
    print(f"\nXLA_FLAGS: {flags}\n")
    print("| device | what | precision | runs | µs per step | projected 2000 episodes | compile s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        if r["kind"] == "reproducibility":
            print(f"| {r['device']} | same state twice identical: {r['same_state_twice_identical']}; "
                  f"half batch identical: {r['half_batch_identical']} (max diff {r['half_batch_max_abs_diff']:.3g}) "
                  f"| {r['precision']} | {r['runs']} | | | |")
            continue
        proj = f"{r['projected_full_protocol_s']:.0f} s" if "projected_full_protocol_s" in r else "—"
        print(f"| {r['device']} | {r['kind']} | {r['precision']} | {r['runs']} | {r['us_per_step']:.0f} | {proj} | {r['compile_s']:.1f} |")
    if args.json:
        io_utils.write_json(args.json, {"xla_flags": flags, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
