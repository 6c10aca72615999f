"""Runs per second against device count: the run axis sharded with jax.sharding.

    python benchmarks/bench_shard.py [--config configs/paper.yaml] [--episodes 2]
        [--devices 1 2 4] [--runs-per-device 0] [--json PATH]

For each device count d it shards the config's runs (agents × seeds; or
``--runs-per-device`` × d runs when given, to keep each device's load fixed) over the
first d devices, compiles one chunk of ``--episodes`` episodes, runs it, and reports
run-episodes per second and the time per loop step. On a CPU, fake devices come from
XLA_FLAGS=--xla_force_host_platform_device_count=N (they share the same cores, so
their numbers show that sharding works, not a speed-up).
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
import numpy as np  # noqa: E402

from apfjax import config, experiment, io_utils, parallel  # noqa: E402
from apfjax.train import make_train  # noqa: E402


def bench(cfg: config.Config, episodes: int, n_devices: int) -> dict:
    mesh = parallel.make_mesh(n_devices)
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    n_pad = parallel.padded_size(layout.n_runs, mesh)
    state = parallel.put(jax.jit(program.init)(*parallel.pad_runs(experiment.run_inputs(layout), n_pad)), mesh)
    fn = parallel.jit_chunk(program.run_chunk, episodes, mesh)
    t0 = time.perf_counter()
    state2, m = fn(state)  # compile + warm-up
    m = parallel.fetch_metrics(m)
    first_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, m = fn(state2)
    m = parallel.fetch_metrics(m)
    seconds = time.perf_counter() - t0
    compile_s = first_s - seconds
    iters = int(np.asarray(m.length).max(axis=1).sum())
    return {"device": settings.device_label(), "n_devices": n_devices,
            "runs": layout.n_runs, "episodes": episodes, "seconds": seconds,
            "run_episodes_per_s": layout.n_runs * episodes / seconds,
            "us_per_loop_step": seconds / iters * 1e6, "compile_s": compile_s}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/paper.yaml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--devices", type=int, nargs="+", default=None)
    p.add_argument("--runs-per-device", type=int, default=0)
    p.add_argument("--json")
    args = p.parse_args(argv)
    base = config.load(args.config, config.parse_overrides(args.set))
    base = base.replace(**{"train.episodes": args.episodes, "train.chunk_episodes": args.episodes})
    counts = args.devices or sorted({1, len(jax.devices())})
    rows = []
    for d in counts:
        cfg = base
        if args.runs_per_device:
            cfg = base.replace(**{"train.seeds": max(1, args.runs_per_device * d // len(base.agents))})
        rows.append(bench(cfg, args.episodes, d))
        print(json.dumps(rows[-1]), flush=True)
    print("\n| device | devices | runs | run-episodes/s | µs per loop step | compile s |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['device']} | {r['n_devices']} | {r['runs']} | {r['run_episodes_per_s']:.1f} | "
              f"{r['us_per_loop_step']:.0f} | {r['compile_s']:.1f} |")
    if args.json:
        io_utils.write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
