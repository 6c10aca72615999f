"""How closely the dynamic step's servos track their targets, over random-action episodes.

    python benchmarks/lib/servo_census.py [--episodes 20] [--seed 0] [--json FILE]

Runs C MuJoCo's Gymnasium env (``envs/gym.py``, dynamic step mode, the default options
otherwise) for ``--episodes`` episodes of ``env.max_steps`` steps from the start pose,
twice: with actions uniform in [-1, 1]^3, and with every action component at -1 or +1
(random signs). Episodes run on past termination: the dynamic step's physics has no
contact constraints, so a collision does not change the motion. It records, with the
same definitions as ``tests/test_gym.py``:

* tracking error (rad): ``|q - target|`` of the controlled joints after each step,
  where ``target`` is the step's clipped target ``clip(q + action * action_scale)``;
* speed (rad/s): ``|q' - q| / dt`` of every joint over each physics substep;
* overshoot (rad): how far any joint ends a step past its limit (``jnt_range``);
  MuJoCo's joint limits are soft constraints;
* torque share: the torque each servo applies, ``kp (ctrl - q) - kv qdot'`` with the
  velocity ``qdot'`` that the implicit integrator solves for, over the authors' joint
  force limits, at its largest per joint.

Deterministic: episode e resets with ``seed + e`` (the default fixed goal does not depend
on it), and each case draws its actions from its own ``numpy.random.default_rng(seed)``.
The largest torque share depends on the few hardest steps, so on the seed and the
episode count: 49% (uniform) with ``--seed 2``, 52% with ``--seed 0``, 97% over 200
episodes with ``--seed 2``. A few seconds on one core for 20 episodes.
"""

from __future__ import annotations

import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository
sys.path.insert(0, ROOT)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from envs.gym import BaxterReachEnv  # noqa: E402
from benchmarks.lib import census_cli  # noqa: E402

ENV_OPTIONS = {"step_mode": "dynamic"}
JOINTS = ("S0", "S1", "E0", "E1", "W0", "W1", "W2")
AUTHORS_FORCE_LIMITS = np.array([100, 100, 50, 50, 15, 15, 15])  # N m, S0..W2, the authors' scene
CASES = ("uniform", "sign")


def random_actions(rng: np.random.Generator, case: str) -> np.ndarray:
    """One action (3,) float32: uniform in [-1, 1], or each component -1 or +1."""
    if case == "uniform":
        return rng.uniform(-1.0, 1.0, 3).astype(np.float32)
    return rng.choice(np.array([-1.0, 1.0], np.float32), 3)


def census(episodes: int, seed: int, case: str) -> dict:
    """Tracking, speed, limit and torque figures over ``episodes`` episodes of one case."""
    env = BaxterReachEnv(**ENV_OPTIONS)
    model = env._physics
    kp, kv, dt = model.actuator_gainprm[:, 0], -model.actuator_biasprm[:, 2], model.opt.timestep
    low, high = env.model.jnt_range.T
    ctrl_low, ctrl_high = env._low[env._ctrl], env._high[env._ctrl]
    torque, speed, error, overshoot = [], [], [], []
    physics_step = mujoco.mj_step

    def recording_step(m, d):  # the env's physics step, noting the servo torque and joint speed
        q, ctrl = d.qpos.copy(), d.ctrl.copy()
        physics_step(m, d)
        torque.append(np.abs(kp * (ctrl - q) - kv * d.qvel))
        speed.append(np.abs(d.qpos - q) / dt)

    rng = np.random.default_rng(seed)
    mujoco.mj_step = recording_step
    try:
        for episode in range(episodes):
            env.reset(seed=seed + episode)
            for _ in range(env.max_steps):
                action = random_actions(rng, case)
                target = np.clip(env._q[env._ctrl] + action * env.action_scale, ctrl_low, ctrl_high)
                env.step(action)
                error.append(np.abs(env._q[env._ctrl] - target))
                overshoot.append(np.maximum(low - env.data.qpos, env.data.qpos - high))
    finally:
        mujoco.mj_step = physics_step
    error, speed, overshoot = np.array(error), np.array(speed), np.array(overshoot)
    share = np.array(torque).max(axis=0) / AUTHORS_FORCE_LIMITS
    nearest = int(np.argmax(share))
    return {"case": case, "episodes": episodes, "steps": len(error), "substeps": len(speed),
            "error_mean_rad": float(error.mean()), "error_max_rad": float(error.max()),
            "speed_max_rad_s": float(speed.max()), "overshoot_max_rad": float(max(overshoot.max(), 0.0)),
            "torque_share_max": float(share[nearest]), "torque_share_nearest_joint": JOINTS[nearest],
            "torque_share_nearest_limit_nm": int(AUTHORS_FORCE_LIMITS[nearest]),
            "torque_share_per_joint": [round(float(s), 4) for s in share]}


def sentence(uniform: dict, sign: dict) -> str:
    u, s = uniform, sign
    return (f"Over {u['steps']:,} uniform random steps ({u['episodes']} episodes from the start pose, C MuJoCo) a "
            f"step ends {u['error_mean_rad']:.3f} rad from its target on average ({u['error_max_rad']:.3f} rad at "
            f"most), the joints move at up to {u['speed_max_rad_s']:.1f} rad/s and end within "
            f"{1e3 * u['overshoot_max_rad']:.1f} mrad of their limits (MuJoCo's joint limits are soft), and the "
            f"torques the servos apply stay below {100 * u['torque_share_max']:.0f}% of the authors' joint force "
            f"limits ({u['torque_share_nearest_joint']}'s {u['torque_share_nearest_limit_nm']} N·m is the nearest). "
            f"With every action at ±1: {s['error_mean_rad']:.3f} rad on average, "
            f"{1e3 * s['overshoot_max_rad']:.1f} mrad and {100 * s['torque_share_max']:.0f}%.")


def main(argv=None) -> int:
    args = census_cli.parse_args(__doc__.splitlines()[0], argv, 20, "episodes per case",
                                 "also write the figures and the command to FILE")
    start = time.perf_counter()
    results = {case: census(args.episodes, args.seed, case) for case in CASES}
    seconds = time.perf_counter() - start
    for key in results["uniform"]:
        print(f"{key:30s} " + "  ".join(f"{str(results[c][key]):>14s}" if isinstance(results[c][key], (str, list))
                                        else f"{results[c][key]:>14.6g}" for c in CASES))
    print(f"{'seconds':30s} {seconds:14.1f}")
    print(sentence(results["uniform"], results["sign"]))
    if args.json:
        census_cli.write_record(args.json, __file__, argv, ENV_OPTIONS, args.seed, {"results": results}, seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
