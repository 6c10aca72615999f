"""Where one RL step's time goes on a GPU: variants of the step and a kernel profile.

    python benchmarks/probe_step.py [--config configs/paper.yaml] [--set KEY=VALUE]
        [--naive ours masked dense unaligned] [--chunk] [--before] [--profile] [--checkpoint]
        [--json PATH]

Rows (all on the config's 40 runs):
- ``update:<variant>``: the vmapped DDPG update alone inside ``lax.scan`` (the brief's
  naive probe, ``bench_train.bench_naive``): as shipped (``ours``: on a GPU the folded
  bias matrix is multiplied with its zero pad rows, K = 520), with the learn mask traced
  (``masked``), with a plain Dense layer's separate bias (``dense``), and with the CPU's
  product [x, 1] @ W[:513] (``unaligned``, what the GPU ran before).
- ``chunk``: the full training chunk (µs per loop step), with a digest of its results
  (final state and metrics): run it in two processes with APFJAX_CACHE_DIR= (no
  compile cache) to see whether a fresh compile reproduces the numbers bitwise.
  ``--before`` adds ``chunk:before``: the same with MJX's own quaternion helper instead
  of ``envs/_mjx_patches.py`` and the unaligned product (the step as it was before both).
- ``--profile``: that chunk under jax.profiler; the GPU kernels per loop step, the time
  the GPU was busy per step against the wall time per step, and the kernels that
  take the most time. XLA_FLAGS decide command buffers, determinism and so on, so
  run this once per flag set (``benchmarks/results/probe_*.json``).
"""

from __future__ import annotations

import argparse
import glob
import hashlib
import json
import os
import sys
import tempfile
import time
from collections import defaultdict

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import envs  # noqa: E402,F401
from apfjax import settings  # noqa: E402

settings.apply_before_jax()

import flax.linen as nn  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from apfjax import config, io_utils, networks  # noqa: E402
from bench_train import _compile_chunk, bench_naive  # noqa: E402  (same folder)


def bench_update(cfg, variant: str) -> dict:
    """The vmapped DDPG update alone (``bench_train.bench_naive``) with ``variant``'s layer."""
    saved = networks.Affine, networks._padded_product
    if variant == "dense":
        networks.Affine = lambda features: nn.Dense(features)  # noqa: E731
    elif variant == "unaligned":
        networks._padded_product = lambda: False  # [x, 1] @ W[:in + 1], K = 513: the CPU's product
    try:
        n_runs = len(cfg.agents) * cfg.train.seeds
        r = bench_naive(cfg, n_runs, cfg.train.matmul_precision, masked=variant == "masked")
    finally:
        networks.Affine, networks._padded_product = saved
    return {"what": f"update:{variant}", "runs": n_runs, "us_per_step": r["us_per_step"], "compile_s": r["compile_s"]}


def bench_chunk(cfg, episodes: int, profile: bool):
    """(row, state after the chunk): µs per loop step of one training chunk (median of 3)."""
    layout, state, compiled, compile_s = _compile_chunk(cfg, episodes)
    jax.block_until_ready(compiled(state))  # warm-up
    times, digests = [], []
    for _ in range(3):
        t0 = time.perf_counter()
        after, m = jax.block_until_ready(compiled(state))
        times.append(time.perf_counter() - t0)
        digests.append(digest((after, m)))
    sec = float(np.median(times))
    iters = int(np.asarray(m.length).max(axis=1).sum())
    row = {"what": "chunk", "runs": layout.n_runs, "episodes": episodes, "loop_steps": iters,
           "us_per_step": sec / iters * 1e6, "compile_s": compile_s, "precision": cfg.train.matmul_precision,
           "digest": digests[0], "repeats_identical": len(set(digests)) == 1}
    if profile:
        row.update(profile_call(compiled, state, iters))
    return row, after


def digest(tree) -> str:
    """sha256 of every leaf's bytes: equal digests mean bitwise equal results, so two
    processes (fresh compiles) can be compared by their printed digests."""
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(tree):
        h.update(np.ascontiguousarray(np.asarray(leaf)).tobytes())
    return h.hexdigest()[:16]


def bench_checkpoint(state) -> dict:
    """Seconds to copy the whole train state to the host and to write it with orbax."""
    from apfjax import checkpoint

    nbytes = sum(x.nbytes for x in jax.tree.leaves(state))
    metrics = {"x": np.zeros((jax.tree.leaves(state)[0].shape[0], 2000), np.float32)}
    t0 = time.perf_counter()
    host = jax.device_get(state)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        mngr = checkpoint.manager(d)
        checkpoint.save(mngr, 1, host, metrics, {"episodes_done": 1})
        t2 = time.perf_counter()
        checkpoint.save(mngr, 2, state, metrics, {"episodes_done": 2})
        t3 = time.perf_counter()
    return {"what": "checkpoint", "state_mb": nbytes / 2**20, "to_host_s": t1 - t0, "save_host_s": t2 - t1,
            "save_device_s": t3 - t2, "us_per_step": float("nan"), "compile_s": float("nan")}


def profile_call(fn, arg, iters: int) -> dict:
    """GPU kernel statistics of one call of ``fn(arg)``, per loop step."""
    from jax.profiler import ProfileData

    with tempfile.TemporaryDirectory() as d:
        jax.profiler.start_trace(d)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(arg))
        wall = time.perf_counter() - t0
        jax.profiler.stop_trace()
        paths = glob.glob(os.path.join(d, "**", "*.xplane.pb"), recursive=True)
        data = ProfileData.from_file(paths[0])
    per_name, lines, spans = defaultdict(lambda: [0, 0.0]), {}, []
    gpu_lines = [ln for pl in data.planes if pl.name.startswith("/device:GPU") for ln in pl.lines]
    kernel_lines = [ln for ln in gpu_lines if "Stream" in ln.name] or [
        ln for ln in gpu_lines if ln.name not in ("XLA Modules", "XLA Ops", "Steps", "Launch Stats")]
    for line in gpu_lines:
        lines[line.name] = len(list(line.events))
    for line in kernel_lines:
        for e in line.events:
            per_name[e.name][0] += 1
            per_name[e.name][1] += e.duration_ns
            spans.append((e.start_ns, e.start_ns + e.duration_ns))
    spans.sort()
    busy, end = 0.0, -1.0
    for s, e in spans:  # union of kernel intervals over all streams
        if s > end:
            busy += e - s
            end = e
        elif e > end:
            busy += e - end
            end = e
    top = sorted(per_name.items(), key=lambda kv: -kv[1][1])[:25]
    return {
        "profile_wall_us_per_step": wall / iters * 1e6,
        "kernels_per_step": sum(v[0] for v in per_name.values()) / iters,
        "gpu_busy_us_per_step": busy / 1e3 / iters,
        "gpu_lines": lines,
        "top_kernels": [{"name": k[:90], "per_step": v[0] / iters, "us_per_step": v[1] / 1e3 / iters} for k, v in top],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="configs/paper.yaml")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--chunk", action="store_true", help="time a training chunk")
    p.add_argument("--naive", nargs="*", default=[], help="update variants: ours masked dense unaligned")
    p.add_argument("--profile", action="store_true", help="profile the chunk")
    p.add_argument("--checkpoint", action="store_true", help="time a checkpoint of the chunk's state")
    p.add_argument("--before", action="store_true",
                   help="also time the chunk without the MJX patch and with the unaligned product")
    p.add_argument("--label", default="")
    p.add_argument("--json")
    args = p.parse_args(argv)
    cfg = config.load(args.config, config.parse_overrides(args.set))
    rows = [bench_update(cfg, v) for v in args.naive]
    if args.chunk or args.profile or args.checkpoint:
        row, state = bench_chunk(cfg, args.episodes, args.profile)
        rows.append(row)
        if args.before:
            from envs import _mjx_patches

            _mjx_patches.uninstall()
            saved, networks._padded_product = networks._padded_product, lambda: False
            try:
                old, _ = bench_chunk(cfg, args.episodes, args.profile)
            finally:
                _mjx_patches.install()
                networks._padded_product = saved
            rows.append({**old, "what": "chunk:before"})
        if args.checkpoint:
            rows.append(bench_checkpoint(state))
    flags = os.environ.get("XLA_FLAGS", "")
    device = settings.device_label()
    for r in rows:
        r.update(device=device, xla_flags=flags, label=args.label)
        print(json.dumps({k: v for k, v in r.items() if k not in ("top_kernels", "gpu_lines")}), flush=True)
        if "top_kernels" in r:
            print("  gpu lines:", r["gpu_lines"])
            for k in r["top_kernels"]:
                print(f"  {k['us_per_step']:8.1f} µs  {k['per_step']:6.2f}×  {k['name']}")
    print(f"\n{device}  XLA_FLAGS={flags}  {args.label}")
    print("| what | µs per step | compile s | kernels/step | GPU busy µs/step |")
    print("|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['what']} | {r['us_per_step']:.0f} | {r['compile_s']:.1f} | "
              f"{r.get('kernels_per_step', float('nan')):.0f} | {r.get('gpu_busy_us_per_step', float('nan')):.0f} |")
    for r in rows:  # one greppable line per chunk, for the scripts that compare processes
        if "digest" in r:
            print(f"summary: {args.label} {r['what']} {r['us_per_step']:.0f} us/step, "
                  f"{r.get('kernels_per_step', float('nan')):.0f} kernels, digest {r['digest']}, "
                  f"repeats identical {r['repeats_identical']}")
    if args.json:
        io_utils.write_json(args.json, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
