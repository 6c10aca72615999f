"""Environment throughput: Baxter reach env steps per second, vmapped worlds, per step mode.

    python benchmarks/bench_env.py [--steps 200] [--dynamic-steps 50] [--worlds 1 20 40]
        [--modes kinematic dynamic] [--repeats 5] [--collision-checks every_substep final_pose]
        [--compare-cpu-flag] [--json PATH] [--xml PATH]

For every (mode, worlds) it jits one call = ``lax.scan`` over ``steps`` steps of
``vmap(env.step)`` with random actions in [-1, 1], times its compile (lower + compile),
runs it once to warm up, then times ``--repeats`` calls with ``block_until_ready`` and
keeps the median. In dynamic mode each of ``--collision-checks`` is its own program; they
are timed in alternating rounds. Reported: µs per step (one vmapped call of step, i.e. the call time
divided by ``steps``), env-steps/s (worlds × steps / call time), and the compile time.
Episodes are not reset inside the call: a finished world keeps stepping, at the same cost.

It runs on whatever backend JAX picks (a GPU where there is one, else the CPU). The
persistent compilation cache is turned off so that the compile column is a real compile.
Writes ``benchmarks/results/env_<device>.json`` (``--json`` to choose) and prints a table.

``--compare-cpu-flag`` also times kinematic mode at 20 worlds on the CPU in two
subprocesses, with XLA's default fusion emitters and with the ``envs`` flag
(--xla_cpu_use_fusion_emitters=false); XLA reads XLA_FLAGS once per process, hence the
subprocesses. The default path takes ~1 s per step, so it runs only ``--flag-steps``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import envs
from envs.options import COLLISION_CHECKS, STEP_MODES
from apfjax import io_utils, provenance  # first: importing apfjax sets the XLA flags before JAX starts

import jax

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")

FLAG_NAME = "xla_cpu_use_fusion_emitters"


def _compiled_rollout(mode: str, worlds: int, steps: int, seed: int, collision_check: str):
    """(compiled lax.scan of ``steps`` vmapped env steps, its state and actions, compile s)."""
    env = envs.make("baxter_reach", step_mode=mode, collision_check=collision_check)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), worlds))
    actions = jax.random.uniform(jax.random.PRNGKey(seed + 1), (steps, worlds, env.action_size),
                                 minval=-1.0, maxval=1.0)
    vstep = jax.vmap(env.step)

    def rollout(s, acts):
        def body(s, a):
            s = vstep(s, a)
            return s, s.reward

        return jax.lax.scan(body, s, acts)

    t0 = time.perf_counter()
    compiled = jax.jit(rollout).lower(state, actions).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(state, actions))  # warm-up
    return compiled, state, actions, compile_s


def bench(mode: str, worlds: int, steps: int, repeats: int, seed: int = 0,
          collision_checks=("every_substep",)) -> list[dict]:
    """One row per collision check: compile each variant, then time them in alternating
    rounds (``repeats`` calls each), so that a shared CPU's load falls on all alike."""
    variants = {c: _compiled_rollout(mode, worlds, steps, seed, c) for c in collision_checks}
    times = {c: [] for c in variants}
    for _ in range(repeats):
        for check, (compiled, state, actions, _) in variants.items():
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(state, actions))
            times[check].append(time.perf_counter() - t0)
    rows = []
    for check, (*_, compile_s) in variants.items():
        call_s = statistics.median(times[check])
        rows.append({
            "device": provenance.device_label(),
            "mode": mode,
            "collision_check": check,
            "worlds": worlds,
            "steps": steps,
            "repeats": repeats,
            "us_per_step": call_s / steps * 1e6,
            "env_steps_per_s": worlds * steps / call_s,
            "compile_s": compile_s,
            "call_s": times[check],
            "xla_flags": os.environ.get("XLA_FLAGS", ""),
        })
    return rows


def _flag_child(emitters_on: bool, steps: int, repeats: int) -> dict:
    """Run one kinematic, 20-world bench on the CPU in a subprocess with the given flag."""
    flags = " ".join(f for f in os.environ.get("XLA_FLAGS", "").split() if FLAG_NAME not in f)
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=f"{flags} --{FLAG_NAME}={'true' if emitters_on else 'false'}".strip())
    cmd = [sys.executable, os.path.abspath(__file__), "--_child", "--steps", str(steps),
           "--repeats", str(repeats)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["device"] += " (fusion emitters on: XLA default)" if emitters_on else " (emitters off: envs flag)"
    return row


def table(rows) -> str:
    lines = ["| device | mode | worlds | steps/call | µs per step | env-steps/s | compile s |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        check = r.get("collision_check", "every_substep")
        mode = r["mode"] + (f" ({check})" if r["mode"] == "dynamic" and check != "every_substep" else "")
        lines.append(f"| {r['device']} | {mode} | {r['worlds']} | {r['steps']} | {r['us_per_step']:,.1f} "
                     f"| {r['env_steps_per_s']:,.0f} | {r['compile_s']:.1f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=200, help="steps per call, kinematic mode")
    p.add_argument("--dynamic-steps", type=int, default=50, help="steps per call, dynamic mode")
    p.add_argument("--worlds", type=int, nargs="+", default=[1, 20, 40])
    p.add_argument("--modes", nargs="+", default=list(STEP_MODES), choices=list(STEP_MODES))
    p.add_argument("--repeats", type=int, default=5, help="timed calls; the median is reported")
    p.add_argument("--collision-checks", nargs="+", default=[next(iter(COLLISION_CHECKS))],
                   choices=list(COLLISION_CHECKS),
                   help="the env's collision_check values to time in dynamic mode, in alternating rounds")
    p.add_argument("--compare-cpu-flag", action="store_true",
                   help="also time kinematic/20 worlds on the CPU with and without the fusion-emitter flag")
    p.add_argument("--flag-steps", type=int, default=3, help="steps per call for --compare-cpu-flag")
    p.add_argument("--flag-repeats", type=int, default=3)
    p.add_argument("--json", help="output file (default benchmarks/results/env_<device>.json)")
    p.add_argument("--xml", help="time this MJCF instead of envs/assets/baxter.xml (same bodies and sites)")
    p.add_argument("--_child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    jax.config.update("jax_enable_compilation_cache", False)
    if args.xml:
        import envs.baxter_reach

        envs.baxter_reach.XML_PATH = os.path.abspath(args.xml)
    if args._child:  # one row for --compare-cpu-flag, as JSON on the last line
        print(json.dumps(bench("kinematic", 20, args.steps, args.repeats)[0]))
        return

    rows = []
    for mode in args.modes:
        steps = args.steps if mode == "kinematic" else args.dynamic_steps
        checks = args.collision_checks if mode == "dynamic" else [next(iter(COLLISION_CHECKS))]
        for n in args.worlds:
            for row in bench(mode, n, steps, args.repeats, collision_checks=checks):
                rows.append(row)
                print(f"  {mode:9s} {row['collision_check']:13s} {n:3d} worlds: {row['us_per_step']:10.1f} "
                      f"µs/step, compile {row['compile_s']:.1f} s", file=sys.stderr, flush=True)
    if args.compare_cpu_flag:
        for on in (False, True):
            rows.append(_flag_child(on, args.flag_steps, args.flag_repeats))
            print(f"  cpu flag child (emitters {'on' if on else 'off'}) done", file=sys.stderr, flush=True)

    print(table(rows))
    path = args.json or os.path.join(RESULTS, f"env_{provenance.device_slug()}.json")
    io_utils.write_json(path, {"device": provenance.device_label(), "jax": jax.__version__,
                               "command": " ".join(["python", "benchmarks/bench_env.py", *(argv or sys.argv[1:])]),
                               "source_digest": provenance.source_digest(), "rows": rows})
    print(f"written: {path}")


if __name__ == "__main__":
    main()
