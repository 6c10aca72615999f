"""Cost per seed-step: Stable-Baselines3 DDPG on the Gymnasium env vs apfjax's jitted loop.

    python benchmarks/bench_peer.py [--sb3-steps 3000] [--seeds 1 8] [--episodes 1] [--torch-threads 1]
        [--json benchmarks/results/peer_cpu.json]

Both sides use the paper's sizes: actor and critic MLPs 512-512, batch 64, replay
10,000, gamma 0.99, tau 0.005, one update per env step, the kinematic task with
max_steps 100, on the CPU this runs on.

- peer: SB3 ``DDPG("MlpPolicy")`` (PyTorch) on ``envs.gym.BaxterReachEnv`` (C MuJoCo),
  one seed, ``--sb3-steps`` env steps (the first ``learning_starts`` = 64 steps are
  not timed: SB3 does no update before the batch fills). Its cost per seed-step is
  wall time / env steps (and CPU time, all threads, / env steps: on a shared
  machine the CPU time is the steadier figure). SB3 has one learning rate for both nets (0.01, the paper's
  actor rate) and Gaussian action noise (sigma 0.1); the APF shaping is not in it.
- ours: ``train.apf = [false]`` (the agent ddpg, APF off), ``--seeds`` runs in one jitted chunk of
  ``--episodes`` episodes on MJX, timed on its second call (compile excluded). Its
  cost per seed-step is wall time / (loop iterations x runs): every run is stepped
  (act, env step, replay write, update) at every iteration, also after its episode
  ended (masked), so this counts the work done, not only env steps taken.

Needs the ``peer`` extra (gymnasium, stable-baselines3 and torch).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import envs  # noqa: E402,F401
from apfjax import settings  # noqa: E402

settings.apply_before_jax()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from apfjax import io_utils  # noqa: E402
from apfjax import config
from apfjax.training import experiment, parallel
from apfjax.config import presets
from apfjax.host import provenance
from apfjax.training.train import make_train  # noqa: E402

LEARNING_STARTS = 64


def ours(seeds: int, episodes: int) -> dict:
    cfg = config.load(presets.default_config(), {
        "train.apf": [False], "train.seeds": seeds, "train.episodes": episodes, "train.chunk_episodes": episodes,
    })
    layout = experiment.make_layout([cfg])
    program = make_train(cfg)
    state = parallel.jit_init(program.init)(*experiment.run_inputs(layout))
    chunk = jax.jit(lambda s: program.run_chunk(s, episodes))
    t0 = time.perf_counter()
    compiled = chunk.lower(state).compile()
    compile_s = time.perf_counter() - t0
    state, _ = jax.block_until_ready(compiled(state))  # warm: buffers fill, as in a long run
    t0, c0 = time.perf_counter(), time.process_time()
    _, m = jax.block_until_ready(compiled(state))
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    lengths = np.asarray(m.length)  # (episodes, runs)
    iterations = int(lengths.max(axis=1).sum())
    return {
        "kind": "apfjax_ddpg_chunk", "runs": seeds, "episodes": episodes, "loop_iterations": iterations,
        "run_steps_taken": int(lengths.sum()), "seconds": seconds, "compile_s": compile_s,
        "cpu_s": cpu, "us_per_seed_step": seconds / (iterations * seeds) * 1e6,
        "cpu_us_per_seed_step": cpu / (iterations * seeds) * 1e6,
        "us_per_seed_step_taken": seconds / lengths.sum() * 1e6,
    }


def peer(steps: int, threads: int) -> dict:
    import stable_baselines3
    import torch

    torch.set_num_threads(threads)
    from stable_baselines3 import DDPG
    from stable_baselines3.common.noise import NormalActionNoise

    from envs.gym import BaxterReachEnv

    env = BaxterReachEnv(max_steps=100)
    model = DDPG(
        "MlpPolicy", env, learning_rate=0.01, buffer_size=10_000, learning_starts=LEARNING_STARTS, batch_size=64,
        tau=0.005, gamma=0.99, train_freq=1, gradient_steps=1, policy_kwargs={"net_arch": [512, 512]},
        action_noise=NormalActionNoise(np.zeros(3), 0.1 * np.ones(3)), seed=0, device="cpu", verbose=0,
    )
    model.learn(LEARNING_STARTS)  # fill the first batch (no updates yet), not timed
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "kind": "sb3_ddpg", "sb3": stable_baselines3.__version__, "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(), "env_steps": steps, "seconds": seconds,
        "cpu_s": cpu, "us_per_seed_step": seconds / steps * 1e6, "cpu_us_per_seed_step": cpu / steps * 1e6,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sb3-steps", type=int, default=3000)
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 8])
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch intra-op threads (1: with 2 on a busy 2-core machine, its OpenMP workers spin "
                        "and one 512-512 update took ~10x the CPU time)")
    p.add_argument("--json", default=os.path.join("benchmarks", "results", "peer_cpu.json"))
    args = p.parse_args(argv)
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        print("stable-baselines3 is not installed: pip install -e '.[peer]'", file=sys.stderr)
        return 2
    rows = [peer(args.sb3_steps, args.torch_threads)]
    print(f"SB3 DDPG (torch, C MuJoCo), 1 seed: {rows[0]['us_per_seed_step']:.0f} us wall, "
          f"{rows[0]['cpu_us_per_seed_step']:.0f} us CPU per seed-step over {args.sb3_steps} steps", flush=True)
    for s in args.seeds:
        r = ours(s, args.episodes)
        rows.append(r)
        print(f"apfjax DDPG (one jitted chunk, MJX), {s} seeds: {r['us_per_seed_step']:.0f} us wall, "
              f"{r['cpu_us_per_seed_step']:.0f} us CPU per seed-step ({r['loop_iterations']} loop iterations x "
              f"{s} runs; {r['us_per_seed_step_taken']:.0f} us wall per env step taken); SB3 / ours: "
              f"{rows[0]['us_per_seed_step'] / r['us_per_seed_step']:.2f}x wall, "
              f"{rows[0]['cpu_us_per_seed_step'] / r['cpu_us_per_seed_step']:.2f}x CPU", flush=True)
    io_utils.write_json(args.json, {
        "device": provenance.device_label(), "cpu_count": os.cpu_count(),
        "load_average_1_5_15": os.getloadavg(),  # other processes share the CPU: read the figures with it "python": platform.python_version(),
        "jax": jax.__version__, "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "command": " ".join([os.path.basename(sys.executable), *sys.argv]), "rows": rows,
    })
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
