"""Collisions that final_pose misses, and that contact physics undoes, over random-policy episodes.

    python benchmarks/lib/collision_census.py [--episodes 1500] [--seed 0] [--json FILE]

Runs C MuJoCo's Gymnasium env (``envs/gym.py``: dynamic step mode, box goals, the
default options otherwise) under ``env.collision_check: every_substep`` with uniform
random actions in [-1, 1]^3, and takes every step whose collision ends its episode.
Each such step is replayed from the state it started in, with the same action, on two
more envs:

* ``final_pose``: the same contact-free physics, so the same motion, with only the
  pose after the substeps checked. The steps it does not flag touch an obstacle only
  between their ends.
* ``final_pose`` on physics with MuJoCo's contact constraints on, so the obstacle
  pushes the arm back. Replaying the step alone is exact: no pose before it
  penetrated an obstacle (the episode would have ended), and with zero contact margin
  a contact exerts no force before it penetrates. Of the steps the contact-free
  ``final_pose`` flags, it counts those that end clear of every obstacle.

Deterministic: episode e's goal follows ``env.reset(seed=seed + e)``, the actions one
stream of ``numpy.random.default_rng(seed)``. About a minute on one core for 1,500 episodes.
"""

from __future__ import annotations

import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
sys.path.insert(0, ROOT)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from envs.baxter_reach import CARRIED_FIELDS  # noqa: E402
from envs.gym import BaxterReachEnv  # noqa: E402
from benchmarks.lib import census_cli  # noqa: E402

ENV_OPTIONS = {"step_mode": "dynamic", "goal": "box", "observation": "authors_code"}


def snapshot(env: BaxterReachEnv) -> dict:
    """What ``env.step`` reads of the episode's state: the carried MuJoCo fields, the
    float32 joint angles, the goal and the step count."""
    state = {name: getattr(env.data, name).copy() for name in CARRIED_FIELDS}
    state.update(time=env.data.time, q=env._q.copy(), goal=env._goal.copy(), steps=env._steps)
    return state


def replay(env: BaxterReachEnv, state: dict, action: np.ndarray) -> dict:
    """``env.step(action)`` from ``state`` (a ``snapshot``); returns its info plus
    ``touching`` (the final pose penetrates an obstacle) and ``qpos`` (7,)."""
    for name in CARRIED_FIELDS:
        getattr(env.data, name)[...] = state[name]
    env.data.time = state["time"]
    env._q, env._goal, env._steps = state["q"].copy(), state["goal"].copy(), state["steps"]
    info = env.step(action)[4]
    n = env.data.ncon
    touching = bool(n and np.any(env.data.contact.dist[:n] < 0))
    return dict(info, touching=touching, qpos=env.data.qpos.copy())


def census(episodes: int, seed: int) -> dict:
    """Counts over ``episodes`` random-policy episodes; see the module docstring."""
    env = BaxterReachEnv(**ENV_OPTIONS, collision_check="every_substep")
    final_pose = BaxterReachEnv(**ENV_OPTIONS, collision_check="final_pose")
    with_contacts = BaxterReachEnv(**ENV_OPTIONS, collision_check="final_pose")
    # the env's physics model runs without contact constraints; give this one them back
    with_contacts._physics.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    rng = np.random.default_rng(seed)
    counts = {"episodes": episodes, "steps": 0, "successes": 0, "truncations": 0, "collisions_every_substep": 0,
              "flagged_final_pose": 0, "flagged_final_pose_with_contacts": 0,
              "clear_with_contacts": 0, "success_with_contacts": 0}
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        while True:
            action = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
            before = snapshot(env)
            _, _, terminated, truncated, info = env.step(action)
            counts["steps"] += 1
            if info["collision"]:
                counts["collisions_every_substep"] += 1
                same = replay(final_pose, before, action)
                # the check does not change the physics: the replay ends where the episode did
                assert np.array_equal(same["qpos"], env.data.qpos), "final_pose replay left the trajectory"
                if same["collision"]:
                    counts["flagged_final_pose"] += 1
                    pushed = replay(with_contacts, before, action)
                    counts["flagged_final_pose_with_contacts"] += pushed["collision"]
                    counts["clear_with_contacts"] += not pushed["touching"]
                    counts["success_with_contacts"] += pushed["success"]
            elif terminated:
                counts["successes"] += 1
            elif truncated:
                counts["truncations"] += 1
            if terminated or truncated:
                break
    counts["missed_final_pose"] = counts["collisions_every_substep"] - counts["flagged_final_pose"]
    return counts


def sentence(c: dict) -> str:
    return (f"Over {c['episodes']:,} random-policy episodes (box goals, {c['steps']:,} steps) `final_pose` missed "
            f"{c['missed_final_pose']:,} of the {c['collisions_every_substep']:,} collisions that ended an episode "
            f"under `every_substep`. With MuJoCo's contact constraints on, {c['clear_with_contacts']:,} of the "
            f"{c['flagged_final_pose']:,} colliding `final_pose` steps end clear of the obstacle: a final-pose check "
            f"on that physics flags {c['flagged_final_pose_with_contacts']:,}.")


def main(argv=None) -> int:
    args = census_cli.parse_args(__doc__.splitlines()[0], argv, 1500, "random-policy episodes",
                                 "also write the counts and the command to FILE")
    start = time.perf_counter()
    counts = census(args.episodes, args.seed)
    seconds = time.perf_counter() - start
    for key, value in counts.items():
        print(f"{key:34s} {value:>9,}")
    print(f"{'seconds':34s} {seconds:9.1f}")
    print(sentence(counts))
    if args.json:
        census_cli.write_record(args.json, __file__, argv, ENV_OPTIONS, args.seed, {"counts": counts}, seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
