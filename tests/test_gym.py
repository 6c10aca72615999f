"""The Gymnasium env on C MuJoCo against the MJX env: same observations, rewards,
terminations and truncations step for step on random actions, for both goal modes;
and Gymnasium's own env checker."""

from __future__ import annotations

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


def test_dynamic_mode_follows_the_mjx_env_closely():
    kw = dict(step_mode="dynamic", max_steps=10)
    mjx_env, gym_env = BaxterReach(**kw), BaxterReachEnv(**kw)
    actions = np.random.default_rng(1).uniform(-1, 1, (1, 5, 3)).astype(np.float32)
    obs, rew, _, _ = _mjx_episodes(mjx_env, actions, np.asarray([gym_env.reset()[1]["goal"]]))
    for t in range(5):
        o, r, *_ = gym_env.step(actions[0, t])
        # C MuJoCo integrates in float64, MJX in float32: close, not bitwise
        np.testing.assert_allclose(o, obs[0, t + 1], atol=2e-3, err_msg=f"step {t}")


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


def test_gymnasium_env_checker_passes():
    from gymnasium.utils.env_checker import check_env

    check_env(BaxterReachEnv(max_steps=5), skip_render_check=True)
    check_env(BaxterReachEnv(goal="box", observation="authors_code", max_steps=5), skip_render_check=True)
