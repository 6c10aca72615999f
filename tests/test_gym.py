"""The Gymnasium env on C MuJoCo against the MJX env: same observations, rewards,
terminations and truncations step for step on random actions, for both goal modes;
in dynamic mode the same joints under both collision checks, and the same collision
verdicts except at grazing contacts;
and Gymnasium's own env checker."""

from __future__ import annotations

import itertools
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium", reason="gymnasium is in the test extra: pip install -e '.[test]'")

from envs.baxter_reach import BaxterReach  # noqa: E402
from envs.gym import BaxterReachEnv  # noqa: E402

STEPS = 24
EPISODES = 4


def _mjx_episodes(env: BaxterReach, actions: np.ndarray, goals: np.ndarray):
    """(obs (E, T+1, O), reward, terminated, truncated (E, T)) of the MJX env for the
    given actions (E, T, 3) and goals (E, 3), in one jitted scan."""

    def one(acts, goal):
        s0 = env.reset(jax.random.PRNGKey(0))
        s0 = s0.replace(info=dict(s0.info, goal=goal), obs=env._observe(s0.info["tip"], goal, s0.data.qpos))

        def body(s, a):
            n = env.step(s, a)
            return n, (n.obs, n.reward, n.info["terminated"], n.info["truncated"])

        _, out = jax.lax.scan(body, s0, acts)
        return s0.obs, out

    obs0, (obs, rew, term, trunc) = jax.jit(jax.vmap(one))(jnp.asarray(actions), jnp.asarray(goals))
    obs = np.concatenate([np.asarray(obs0)[:, None], np.asarray(obs)], axis=1)
    return obs, np.asarray(rew), np.asarray(term), np.asarray(trunc)


@pytest.mark.parametrize("goal", ["fixed", "box"])
def test_gym_env_equals_the_mjx_env_step_for_step(goal):
    kw = dict(goal=goal, observation="paper" if goal == "fixed" else "authors_code", max_steps=20)
    mjx_env, gym_env = BaxterReach(**kw), BaxterReachEnv(**kw)
    rng = np.random.default_rng(7)
    # episode 0 wanders and hits the time limit; the others drift (past +-1, which
    # the envs clip) into the joint limits and the torso or pedestal
    actions = rng.uniform(-0.6, 0.6, (EPISODES, STEPS, 3)).astype(np.float32)
    actions[0] *= 0.2
    actions[1:] += 0.9 * np.array([[1, 1, 1], [1, -1, 0], [-1, 1, 0]], np.float32)[:, None]
    goals = np.stack([gym_env.reset(seed=i)[1]["goal"] for i in range(EPISODES)])
    obs, rew, term, trunc = _mjx_episodes(mjx_env, actions, goals)
    seen = {"terminated": 0, "truncated": 0, "collision": 0}
    for e in range(EPISODES):
        o, info = gym_env.reset(options={"goal": goals[e]})
        np.testing.assert_allclose(o, obs[e, 0], atol=1e-5)
        for t in range(STEPS):
            o, r, te, tr, info = gym_env.step(actions[e, t])
            np.testing.assert_allclose(o, obs[e, t + 1], atol=1e-5, err_msg=f"episode {e} step {t}")
            assert r == pytest.approx(float(rew[e, t]), abs=1e-5), (e, t)
            assert (te, tr) == (bool(term[e, t]), bool(trunc[e, t])), (e, t)
            seen["collision"] += info["collision"]
            if te or tr:
                seen["terminated" if te else "truncated"] += 1
                break
    assert seen["terminated"] and seen["truncated"] and seen["collision"], seen


def test_box_goals_come_from_the_rotated_box_and_follow_the_seed():
    env = BaxterReachEnv(goal="box", observation="authors_code")
    goals = np.stack([env.reset(seed=s)[1]["goal"] for s in range(200)])
    c = np.sqrt(0.5)
    u = np.stack([c * goals[:, 0] + c * goals[:, 1], -c * goals[:, 0] + c * goals[:, 1], goals[:, 2]], 1)
    assert np.all(u >= np.array([0.136, -0.866, 0.546]) - 1e-6) and np.all(u <= np.array([0.236, -0.666, 0.646]) + 1e-6)
    np.testing.assert_array_equal(env.reset(seed=3)[1]["goal"], goals[3])


DYN_EPISODES, DYN_STEPS = 10, 100  # 1,000 random dynamic steps
CHECKS = ("every_substep", "final_pose")
LIMIT_SLACK = 3e-3  # rad: MuJoCo's joint limits are soft constraints (time constant >= 2 timesteps)


@pytest.fixture(scope="module")
def dynamic_runs():
    """The dynamic step of both envs under both collision checks on the same 1,000 random
    actions: 10 episodes of 100 steps from the start pose, uniform in [-1, 1] plus a drift
    toward one corner of the (S0, S1, E1) box per episode, so the arm meets its joint
    limits, the torso and the pedestal. The last episode starts with the 0.09 rad E1 step
    that a force-clamped servo overshot in C MuJoCo. Episodes run on past termination
    (the physics has no contacts; each step scores the poses it checks, under
    every_substep its start pose too). The MJX side of all of it is one jitted call.

    Returns {"actions": (E, T, 3), "mjx" / "gym": {check: (qpos (E, T, 7), obs (E, T, 6),
    collision (E, T) bool)}, "depth": {check: (E, T)}}: depth is C MuJoCo's deepest
    contact distance (m) over the poses a step checks, +inf without contacts."""
    kw = dict(step_mode="dynamic", max_steps=DYN_STEPS)
    rng = np.random.default_rng(5)
    drift = np.array(list(itertools.product([-1, 1], repeat=3)) + [[0, 0, 0]] * 2, np.float32)
    actions = (rng.uniform(-1, 1, (DYN_EPISODES, DYN_STEPS, 3)) + 0.3 * drift[:, None]).astype(np.float32)
    actions[-1, 0] = (0.0, 0.0, 0.09 / (np.pi / 16))
    mjx_envs = [BaxterReach(**kw, collision_check=c) for c in CHECKS]

    def episodes(env, acts):
        def one(a):
            def body(s, x):
                n = env.step(s, x)
                return n, (n.data.qpos, n.obs, n.metrics["collision"] > 0)

            return jax.lax.scan(body, env.reset(jax.random.PRNGKey(0)), a)[1]

        return jax.vmap(one)(acts)

    both = jax.jit(lambda acts: [episodes(env, acts) for env in mjx_envs])(jnp.asarray(actions))
    out = {"actions": actions, "mjx": {c: tuple(np.asarray(x) for x in r) for c, r in zip(CHECKS, both)},
           "gym": {}, "depth": {}}
    for check in CHECKS:
        env = BaxterReachEnv(**kw, collision_check=check)
        depths = []
        verdict = env._collided

        def recording_collided():  # the env's own check, noting the deepest contact
            n = env.data.ncon
            depths.append(env.data.contact.dist[:n].min() if n else np.inf)
            return verdict()

        env._collided = recording_collided
        q = np.zeros((DYN_EPISODES, DYN_STEPS, 7))
        obs = np.zeros((DYN_EPISODES, DYN_STEPS, 6), np.float32)
        hit = np.zeros((DYN_EPISODES, DYN_STEPS), bool)
        depth = np.full((DYN_EPISODES, DYN_STEPS), np.inf)
        for e in range(DYN_EPISODES):
            env.reset(seed=e)
            for t in range(DYN_STEPS):
                depths.clear()
                obs[e, t], *_, info = env.step(actions[e, t])
                q[e, t], hit[e, t], depth[e, t] = env.data.qpos, info["collision"], min(depths)
        out["gym"][check], out["depth"][check] = (q, obs, hit), depth
    return out


@pytest.mark.parametrize("check", CHECKS)
def test_dynamic_mode_agrees_with_the_mjx_env_over_1000_random_steps(dynamic_runs, check):
    """Same joints (all seven) to 1e-3 rad after every step, same tip and observation,
    and the same collision verdicts but at grazing contacts: C MuJoCo (float64) and MJX
    (float32) integrate the same servo equations. The joints agree to about 1e-6 rad on all but a few of these
    steps: one starts with S1 and E1 resting on their limits while S0 swings, and the two
    engines' limit constraints respond differently (9e-4 rad, 3e-5 two steps later). A
    verdict may differ only where the deepest contact is within 0.1 mm of touching,
    where float32 decides."""
    q_mjx, obs_mjx, hit_mjx = dynamic_runs["mjx"][check]
    q_gym, obs_gym, hit_gym = dynamic_runs["gym"][check]
    gap = np.abs(q_mjx - q_gym).max(axis=(0, 2))  # (T,) worst joint, worst episode
    assert gap.max() < 1e-3, f"joints differ by {gap.max():.3g} rad, first at step {int(np.argmax(gap > 1e-3))}"
    np.testing.assert_allclose(obs_gym, obs_mjx, atol=1e-3)
    grazing = np.abs(dynamic_runs["depth"][check]) < 1e-4
    differ = hit_gym != hit_mjx
    assert not (differ & ~grazing).any(), np.argwhere(differ & ~grazing)
    assert grazing.sum() <= 5 and hit_gym.sum() > 100, (grazing.sum(), hit_gym.sum())
    # the E1 step: 0.09 rad commanded, most of it reached, never past the target
    assert 0.07 < q_gym[-1, 0, 3] <= 0.09 + 1e-6, q_gym[-1, 0]


def test_dynamic_joints_stay_within_their_limits(dynamic_runs):
    low, high = BaxterReach().mj_model.jnt_range.T
    reached = np.zeros(7, bool)
    for side in ("mjx", "gym"):
        for check in CHECKS:
            q = dynamic_runs[side][check][0].reshape(-1, 7)
            over = np.maximum(low - q, q - high).max(axis=0)
            assert over.max() <= LIMIT_SLACK, (side, check, over)
            reached |= (np.abs(q - low) < 0.01).any(0) | (np.abs(q - high) < 0.01).any(0)
    assert reached[[0, 1, 3]].all(), reached  # the actions drive S0, S1 and E1 into their limits


AUTHORS_FORCE_LIMITS = np.array([100, 100, 50, 50, 15, 15, 15])  # N m, S0..W2, the authors' scene


def test_dynamic_servos_track_like_a_speed_limited_position_loop(monkeypatch):
    """C MuJoCo, 2,000 uniform random steps from the start pose (20 episodes): a step ends
    close to its target, no joint outruns the 1.5 rad/s setpoint, and the torque the
    servos apply, kp (ctrl - q) - kv qdot' with the velocity qdot' that the implicit
    integrator solves for, stays within the authors' joint force limits."""
    import mujoco

    env = BaxterReachEnv(step_mode="dynamic")
    model = env._physics
    kp, kv, dt = model.actuator_gainprm[:, 0], -model.actuator_biasprm[:, 2], model.opt.timestep
    torque, speed = [], []
    physics_step = mujoco.mj_step

    def recording_step(m, d):
        q, ctrl = d.qpos.copy(), d.ctrl.copy()
        physics_step(m, d)
        torque.append(np.abs(kp * (ctrl - q) - kv * d.qvel))
        speed.append(np.abs(d.qpos - q) / dt)

    monkeypatch.setattr(mujoco, "mj_step", recording_step)
    rng = np.random.default_rng(2)
    error = []
    low, high = env._low[env._ctrl], env._high[env._ctrl]
    for e in range(20):
        env.reset(seed=e)
        for _ in range(100):
            action = rng.uniform(-1, 1, 3).astype(np.float32)
            target = np.clip(env._q[env._ctrl] + action * env.action_scale, low, high)
            env.step(action)
            error.append(np.abs(env._q[env._ctrl] - target))
    error, torque, speed = np.array(error), np.array(torque), np.array(speed)
    assert len(torque) == 20 * 100 * env.substeps
    assert error.mean() < 0.005 and error.max() < 0.02, (error.mean(), error.max())
    assert speed.max() <= env.joint_speed_limit, speed.max()
    assert (torque.max(axis=0) < AUTHORS_FORCE_LIMITS).all(), torque.max(axis=0) / AUTHORS_FORCE_LIMITS


def test_final_pose_checks_only_the_pose_after_the_substeps(dynamic_runs):
    """The physics does not depend on the check; final_pose's verdict is C MuJoCo's
    contact test of the final pose, computed here from the joints alone; every_substep
    flags all of those and the steps that touch an obstacle only between their ends."""
    import mujoco

    from envs.baxter_reach import FIXED_GOAL, load_model

    q_every, _, hit_every = dynamic_runs["gym"]["every_substep"]
    q_final, obs_final, hit_final = dynamic_runs["gym"]["final_pose"]
    np.testing.assert_array_equal(q_every, q_final)
    np.testing.assert_allclose(dynamic_runs["mjx"]["final_pose"][0], dynamic_runs["mjx"]["every_substep"][0],
                               atol=1e-5)  # two XLA programs: float32 rounding differs
    model = load_model("authors", "kinematic")
    data = mujoco.MjData(model)
    expected = np.zeros_like(hit_final)
    for e, t in np.ndindex(hit_final.shape):
        data.qpos[:] = q_final[e, t]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        touching = any(data.contact.dist[i] < 0 for i in range(data.ncon))
        success = np.linalg.norm(obs_final[e, t, :3] - np.asarray(FIXED_GOAL, np.float32)) < 0.1
        expected[e, t] = touching and not success
    np.testing.assert_array_equal(hit_final, expected)
    assert hit_final.sum() > 100  # the drifting episodes spend many steps inside obstacles
    assert not (hit_final & ~hit_every).any()
    assert (hit_every & ~hit_final).any()  # steps with a contact only between their ends


def test_collision_check_is_inert_in_kinematic_mode():
    envs_ = [BaxterReachEnv(collision_check=c) for c in CHECKS]
    actions = np.random.default_rng(3).uniform(-1, 1, (3, 30, 3)).astype(np.float32) + 0.6
    collisions = 0
    for e in range(3):
        for env in envs_:
            env.reset(seed=e)
        for a in actions[e]:
            (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = (env.step(a) for env in envs_)
            np.testing.assert_array_equal(o1, o2)
            assert (r1, te1, tr1, i1["collision"]) == (r2, te2, tr2, i2["collision"])
            collisions += i1["collision"]
            if te1 or tr1:
                break
    assert collisions  # the drift reaches the torso or the pedestal


def test_gym_env_refuses_an_unknown_collision_check():
    with pytest.raises(ValueError, match="collision_check='sometimes'.*'every_substep', 'final_pose'"):
        BaxterReachEnv(step_mode="dynamic", collision_check="sometimes")


def test_dynamic_collision_detected_without_resolving_contacts():
    """The dynamic step runs the physics without contact constraints and detects
    contacts at every substep (both envs do). Against C MuJoCo with the scene's contact
    constraints on: the same motion up to the collision, and the collision ends the
    episode at the same step with the same penalty."""
    kw = dict(step_mode="dynamic", max_steps=10)
    gym_env, contact_env = BaxterReachEnv(**kw), BaxterReachEnv(**kw)
    contact_env._dynamic = _contact_resolving_dynamic.__get__(contact_env)
    action = np.ones(3, np.float32)  # S0, S1, E1 all forward: into the torso
    gym_env.reset(seed=0)
    contact_env.reset(seed=0)
    for t in range(10):
        o, r, te, tr, info = gym_env.step(action)
        oc, rc, tc, trc, _ = contact_env.step(action)
        assert (te, tr, r) == (tc, trc, rc), t
        if te or tr:
            break
        np.testing.assert_array_equal(o, oc, err_msg=f"step {t}")
    assert te and info["collision"] and r == -10.0, (t, info)


def _contact_resolving_dynamic(self, target) -> bool:
    """The dynamic step with the scene's own contact constraints (MuJoCo's default)."""
    import mujoco

    max_move = self.joint_speed_limit * self.model.opt.timestep
    goal_ctrl = np.zeros(self.model.nu)
    goal_ctrl[self._ctrl] = target
    setpoint = self.data.qpos[: self.model.nu].copy()
    collided = False
    for _ in range(self.substeps):
        setpoint = setpoint + np.clip(goal_ctrl - setpoint, -max_move, max_move)
        self.data.ctrl[:] = setpoint
        mujoco.mj_step(self.model, self.data)
        collided |= self._collided()
    self._pose()
    self._q = self.data.qpos.astype(np.float32)
    return collided or self._collided()


def test_gymnasium_env_checker_passes_without_warnings():
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's advice (e.g. infinite Box bounds) fails the test
        # made through the registry, so that the checker also tries the other render modes
        check_env(gymnasium.make("apfjax/BaxterReach-v0", max_steps=5, render_mode="rgb_array").unwrapped)
        check_env(BaxterReachEnv(goal="box", observation="authors_code", max_steps=5), skip_render_check=True)
        check_env(BaxterReachEnv(step_mode="dynamic", max_steps=5), skip_render_check=True)


CHECK_CALL = 'check_env(gymnasium.make("apfjax/BaxterReach-v0").unwrapped)'


def test_the_env_checker_on_the_made_env_warns_only_that_it_is_wrapped_and_the_readme_names_the_call():
    """gymnasium.make always wraps (TimeLimit, order and passive checkers), and the
    checker warns of any wrapped env. On the made env that is its only warning; the
    README names the call on the env inside, which passes with warnings as errors."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        check_env(gymnasium.make("apfjax/BaxterReach-v0"))
    messages = [str(w.message) for w in seen]
    assert len(messages) == 1 and "is different from the unwrapped version" in messages[0], messages
    readme = open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "README.md")).read()
    assert f"`{CHECK_CALL}`" in readme
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        eval(CHECK_CALL, {"check_env": check_env, "gymnasium": gymnasium})


@pytest.mark.parametrize("kw", [dict(max_steps=7), dict(max_steps=7, time_limit_quirk=True), {}])
def test_gymnasium_make_builds_the_registered_env_with_its_own_step_limit(kw):
    env = gymnasium.make("apfjax/BaxterReach-v0", **kw)
    limit = BaxterReachEnv(**kw).episode_limit
    assert limit == kw.get("max_steps", 100) + int(kw.get("time_limit_quirk", False))
    assert isinstance(env.unwrapped, BaxterReachEnv) and env.spec.max_episode_steps == limit
    env.reset(seed=0)
    for t in range(1, limit + 1):
        *_, terminated, truncated, _ = env.step(np.zeros(3, np.float32))  # stays put, far from the goal
        assert not terminated and truncated == (t == limit), t


def test_observation_bounds_come_from_the_joint_limits_and_the_reach():
    """Tip within the arm's reach of the origin: 20,000 uniform poses of all seven joints
    by C MuJoCo's kinematics come within 0.5 % of the bound and never pass it; the joints'
    bounds are their limits (kinematic mode clips to them)."""
    import mujoco

    env = BaxterReachEnv(goal="box", observation="authors_code")
    model, data = env.model, env.data
    low, high = model.jnt_range.T
    rng = np.random.default_rng(0)
    tips = []
    for q in rng.uniform(low, high, (20000, 7)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        tips.append(env._tip_pos())
    reach = np.linalg.norm(np.array(tips, np.float64), axis=1).max()
    box = env.observation_space
    np.testing.assert_array_equal(box.low[6:], low[[0, 1, 3]].astype(np.float32))
    np.testing.assert_array_equal(box.high[6:], high[[0, 1, 3]].astype(np.float32))
    assert np.all(box.high[:6] == box.high[0]) and np.all(box.low[:6] == -box.high[0])
    assert 0.995 * box.high[0] < reach <= box.high[0], (reach, box.high[0])
    with pytest.raises(ValueError, match=r"goal=\[2.0, 0.0, 0.0\] is outside the arm's reach"):
        env.reset(options={"goal": [2.0, 0.0, 0.0]})


def test_observations_of_random_episodes_stay_inside_the_box(dynamic_runs):
    """Kinematic episodes that drift into the joint limits and dynamic ones (the 1,000
    steps of ``dynamic_runs``, whose joints pass their soft limits by a little)."""
    env = BaxterReachEnv(goal="box", observation="authors_code", max_steps=40)
    rng = np.random.default_rng(4)
    seen = []
    for e in range(8):
        obs, _ = env.reset(seed=e)
        seen.append(obs)
        drift = np.array([(-1) ** (e >> k) for k in range(3)], np.float32)
        for _ in range(40):
            obs, _, te, tr, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32) + drift)
            seen.append(obs)
            if te or tr:
                break
    seen = np.array(seen)
    assert all(env.observation_space.contains(o) for o in seen)
    at_limit = np.isclose(seen[:, 6:], env.observation_space.low[6:]) | np.isclose(seen[:, 6:], env.observation_space.high[6:])
    assert at_limit.any(axis=0).sum() >= 2, at_limit.any(axis=0)  # the drift reaches the limits
    dynamic = BaxterReachEnv(step_mode="dynamic").observation_space
    obs = dynamic_runs["gym"]["every_substep"][1].reshape(-1, 6)
    assert all(dynamic.contains(o) for o in obs)
    q = dynamic_runs["gym"]["every_substep"][0][..., [0, 1, 3]].reshape(-1, 3)
    assert (q < BaxterReachEnv().observation_space.low[3:]).any() or (q > BaxterReachEnv().observation_space.high[3:]).any()


def test_render_works_headless_after_importing_envs_gym():
    """A fresh interpreter without a display and without MUJOCO_GL: importing envs.gym
    picks EGL before mujoco loads, and render() draws the scene."""
    import subprocess
    import sys

    code = ("import os, numpy as np, envs.gym as g; env = g.BaxterReachEnv(render_mode='rgb_array'); "
            "env.reset(seed=0); f = env.render(); print(os.environ['MUJOCO_GL'], f.shape, f.dtype, int(f.std() > 5))")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["egl", "(240,", "320,", "3)", "uint8", "1"], out.stdout
