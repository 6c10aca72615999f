"""Tests for envs/ (the Baxter reaching task).

Every check compares the environment with something computed independently of it:
a numpy forward-kinematics chain written here from the Rethink URDF's numbers,
C MuJoCo (``mj_kinematics`` / ``mj_collision``) on
the env's own model, and the task's reward rules re-implemented in plain Python.

JIT compilation dominates the run time, so each environment is built and jitted once
per module (module-scoped fixtures) and states are edited in place (goal, joint angles,
step counter) rather than re-created. States keep their exact dtypes so that the jitted
functions never retrace.
"""
from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys

import envs  # noqa: I001  (first: sets XLA_FLAGS before any JAX computation)
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from envs import baxter_reach as br

mjx = br.mjx

CTRL = [0, 1, 3]  # S0, S1, E1 in the qpos order S0 S1 E0 E1 W0 W1 W2
UNCTRL = [2, 4, 5, 6]
SCALE = math.pi / 16
TIP_AT_ZERO = np.array([1.03724, 0.0, 0.19135])  # the URDF's chain at q = 0
FAR_GOAL = (10.0, 10.0, 10.0)  # no success possible: collision is never masked

# --------------------------------------------------------------------------------------
# Independent references
# --------------------------------------------------------------------------------------

PI2 = 1.57079632679
# URDF joints after right_s0 (baxter_facts.md §1): origin xyz, origin rpy; axis z.
URDF_CHAIN = [
    ("right_s1", (0.069, 0.0, 0.27035), (-PI2, 0.0, 0.0)),
    ("right_e0", (0.102, 0.0, 0.0), (PI2, 0.0, PI2)),
    ("right_e1", (0.069, 0.0, 0.26242), (-PI2, -PI2, 0.0)),
    ("right_w0", (0.10359, 0.0, 0.0), (PI2, 0.0, PI2)),
    ("right_w1", (0.01, 0.0, 0.2707), (-PI2, -PI2, 0.0)),
    ("right_w2", (0.115975, 0.0, 0.0), (PI2, 0.0, PI2)),
]
HAND_XYZ = np.array([0.0, 0.0, 0.11355])  # right_hand (fixed), past right_w2
URDF_LOW = np.array([-1.70167993878, -2.147, -3.05417993878, -0.05, -3.059, -1.57079632679, -3.059])
URDF_HIGH = np.array([1.70167993878, 1.047, 3.05417993878, 2.618, 3.059, 2.094, 3.059])


def _rz(a):
    a = np.asarray(a, float)
    c, s, z, o = np.cos(a), np.sin(a), np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _rpy(r, p, y):
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    return _rz(y) @ ry @ rx


def urdf_fk(q):
    """Numpy URDF chain in the right_s0 joint frame at q = 0.

    q: (..., 7). Returns tip (..., 3) and the (origin, axis) of the 7 joints, each (..., 3).
    """
    q = np.asarray(q, float)
    rot = _rz(q[..., 0])
    pos = np.zeros(q.shape[:-1] + (3,))
    joints = [(pos, np.broadcast_to([0.0, 0.0, 1.0], pos.shape))]
    for i, (_, xyz, rpy) in enumerate(URDF_CHAIN):
        pos = pos + rot @ np.asarray(xyz)
        frame = rot @ _rpy(*rpy)
        joints.append((pos, frame[..., :, 2]))
        rot = frame @ _rz(q[..., i + 1])
    return pos + rot @ HAND_XYZ, joints


def ref_reward(d, collided, max_steps):
    """The task's reward, checks in order."""
    if d < 0.1:
        return 1.0
    if collided:
        return -float(max_steps)
    if d > 1.5:
        return -5.0
    if d >= 0.5:
        return -1.0
    return -0.5


def _c_frame(model):
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    sid = model.site("origin").id
    return data.site_xpos[sid].copy(), data.site_xmat[sid].reshape(3, 3).copy()


def c_tip(model, q):
    """Tip in the origin frame by C MuJoCo."""
    pos, rot = _c_frame(model)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    return (data.site_xpos[model.site("tip").id] - pos) @ rot


def c_contacts(model, q):
    """Penetrating contacts by C MuJoCo: list of (geom1, geom2, dist)."""
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    con = data.contact
    return [(int(con.geom1[i]), int(con.geom2[i]), float(con.dist[i])) for i in range(data.ncon) if con.dist[i] < 0]


def c_min_dist(model, q):
    cons = c_contacts(model, q)
    return min((c[2] for c in cons), default=np.inf)


def q7(j124):
    q = np.zeros(7)
    q[CTRL] = j124
    return q


# --------------------------------------------------------------------------------------
# Fixtures and state editing
# --------------------------------------------------------------------------------------


class Jitted:
    """An env with its reset/step jitted once (optionally vmapped)."""

    def __init__(self, env, vmap=False):
        wrap = jax.vmap if vmap else (lambda f: f)
        self.env = env
        self.reset = jax.jit(wrap(env.reset))
        self.step = jax.jit(wrap(env.step))


@pytest.fixture(scope="module")
def kin():
    j = Jitted(envs.make("baxter_reach"))
    j.state0 = j.reset(jax.random.PRNGKey(0))
    return j


@pytest.fixture(scope="module")
def quirk(kin):
    j = Jitted(envs.make("baxter_reach", max_steps=10, time_limit_quirk=True))
    # Same model and goal as `kin`, so its reset state is this env's reset state too;
    # reusing it saves a compile (max_steps and the quirk only change step()).
    j.state0 = kin.state0
    return j


@pytest.fixture(scope="module")
def full():
    j = Jitted(envs.make("baxter_reach", collision="full"))
    j.state0 = j.reset(jax.random.PRNGKey(0))
    return j


@pytest.fixture(scope="module")
def box():
    return Jitted(envs.make("baxter_reach", goal="box", observation="authors_code"), vmap=True)


@pytest.fixture(scope="module")
def dyn():
    j = Jitted(envs.make("baxter_reach", step_mode="dynamic"))
    j.state0 = j.reset(jax.random.PRNGKey(0))
    return j


N_TIP = 100  # tip_fn is only ever traced for (N_TIP, 7): one compile, and no second trace
# (a second trace hits the tracer leak that test_tip_position_jit_retrace shows).


@pytest.fixture(scope="module")
def tip_fn():
    return jax.jit(br.tip_position)


def with_goal(state, goal):
    return state.replace(info={**state.info, "goal": jnp.asarray(goal, jnp.float32)})


def with_qpos(state, q):
    return state.replace(data=state.data.replace(qpos=jnp.asarray(q, jnp.float32)))


def with_step(state, k):
    return state.replace(info={**state.info, "step": jnp.asarray(k, jnp.int32)})


ZERO = jnp.zeros(3, jnp.float32)


def drive(j, state, target, max_iter=60):
    """Step the env with actions until the controlled joints reach ``target``."""
    target = np.asarray(target, np.float32)
    for _ in range(max_iter):
        q = np.asarray(state.data.qpos)[CTRL]
        if np.max(np.abs(q - target)) < 1e-6:
            return state
        action = np.clip((target - q) / j.env.action_scale, -1.0, 1.0)
        state = j.step(state, jnp.asarray(action, jnp.float32))
    raise AssertionError(f"could not drive the joints to {target}; at {q}")


@pytest.fixture(scope="module")
def search_grid():
    lo, hi = URDF_LOW[CTRL], URDF_HIGH[CTRL]
    return [np.linspace(lo[i], hi[i], 11) for i in range(3)]


@pytest.fixture(scope="module")
def folded_q(kin, search_grid):
    """j1, j2, j4 with the deepest arm-torso penetration (C MuJoCo search). Torso =
    the authors' obstacle geoms above the torso origin (the pedestal lies below it)."""
    model = kin.env.mj_model
    torso = {g for g in range(model.ngeom)
             if model.geom_conaffinity[g] & 1 and model.geom_bodyid[g] == model.body("base").id
             and model.geom_pos[g][2] > 0}
    best, best_d = None, 0.0
    for j124 in itertools.product(*search_grid):
        d = min((c[2] for c in c_contacts(model, q7(j124)) if {c[0], c[1]} & torso), default=0.0)
        if d < best_d:
            best, best_d = np.array(j124), d
    assert best is not None and best_d < -0.05, "search found no arm-torso collision"
    return best


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------


def test_reference_chain_reproduces_facts_table():
    """Guards the test's own URDF chain: joint origins and axes of the Rethink URDF."""
    tip, joints = urdf_fk(np.zeros(7))
    origins = [(0, 0, 0), (0.069, 0, 0.27035), (0.171, 0, 0.27035), (0.43342, 0, 0.20135),
               (0.53701, 0, 0.20135), (0.80771, 0, 0.19135), (0.92369, 0, 0.19135)]
    axes = [(0, 0, 1), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0), (0, 1, 0), (1, 0, 0)]
    for (p, a), p_ref, a_ref in zip(joints, origins, axes):
        np.testing.assert_allclose(p, p_ref, atol=1e-5)
        np.testing.assert_allclose(a, a_ref, atol=1e-6)
    np.testing.assert_allclose(tip, TIP_AT_ZERO, atol=1e-5)


def test_tip_at_zero_pose(kin, tip_fn):
    tips = np.asarray(tip_fn(jnp.zeros((N_TIP, 7))))
    assert tips.shape == (N_TIP, 3)
    np.testing.assert_allclose(tips, np.tile(TIP_AT_ZERO, (N_TIP, 1)), atol=1e-3)
    s = kin.state0
    np.testing.assert_allclose(np.asarray(s.obs[:3]), TIP_AT_ZERO, atol=1e-3)
    np.testing.assert_allclose(np.asarray(s.info["tip"]), TIP_AT_ZERO, atol=1e-3)
    np.testing.assert_array_equal(np.asarray(s.data.qpos), np.zeros(7))
    np.testing.assert_array_equal(np.asarray(s.obs[3:]), np.zeros(3))
    assert s.obs.shape == (6,) and kin.env.observation_size == 6 and kin.env.action_size == 3
    np.testing.assert_allclose(float(s.metrics["distance"]),
                               np.linalg.norm(TIP_AT_ZERO - np.array(br.FIXED_GOAL)), atol=1e-3)
    np.testing.assert_allclose(np.asarray(s.info["goal"]), br.FIXED_GOAL, atol=1e-7)


def test_tip_position_jit_retrace():
    """tip_position is jittable: a fresh process jits it for one shape, then another."""
    code = (
        "import envs, jax, jax.numpy as jnp\n"
        "f = jax.jit(envs.tip_position)\n"
        "a = f(jnp.zeros(7)); b = f(jnp.zeros((2, 7)))\n"
        "c = jax.jit(lambda q: envs.tip_position(q) * 1.0)(jnp.zeros((3, 7)))\n"
        "assert a.shape == (3,) and b.shape == (2, 3) and c.shape == (3, 3)\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-1500:]


def test_mjcf_joints_match_urdf_at_zero(kin):
    """C MuJoCo joint anchors/axes (origin frame) equal the URDF chain's; joint limits too."""
    model = kin.env.mj_model
    pos, rot = _c_frame(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    _, joints = urdf_fk(np.zeros(7))
    for jid, (p_ref, a_ref) in enumerate(joints):
        np.testing.assert_allclose((data.xanchor[jid] - pos) @ rot, p_ref, atol=1e-5)
        np.testing.assert_allclose(data.xaxis[jid] @ rot, a_ref, atol=1e-5)
    assert model.nq == 7
    np.testing.assert_allclose(model.jnt_range[:, 0], URDF_LOW, atol=1e-6)
    np.testing.assert_allclose(model.jnt_range[:, 1], URDF_HIGH, atol=1e-6)
    np.testing.assert_allclose(np.asarray(kin.env.joint_low), URDF_LOW, atol=1e-6)
    np.testing.assert_allclose(np.asarray(kin.env.joint_high), URDF_HIGH, atol=1e-6)


def test_origin_frame_placement(kin):
    """The origin site sits at the right S0 frame: (0.064027, -0.259027, 0.129626) from the
    torso, yaw -45° (the URDF), and to_origin / to_world are inverse."""
    model = kin.env.mj_model
    pos, rot = _c_frame(model)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    base = data.body("base")
    np.testing.assert_allclose(base.xpos[2], 0.9242, atol=1e-6)  # floor at torso z -0.9242
    torso_rel = (pos - base.xpos) @ base.xmat.reshape(3, 3)
    np.testing.assert_allclose(torso_rel, [0.064027, -0.259027, 0.129626], atol=1e-5)
    np.testing.assert_allclose(base.xmat.reshape(3, 3).T @ rot, _rz(-math.pi / 4), atol=1e-4)
    x = np.random.default_rng(3).normal(size=(5, 3)).astype(np.float32)
    np.testing.assert_allclose(np.asarray(kin.env.to_origin(kin.env.to_world(x))), x, atol=1e-5)
    np.testing.assert_allclose(np.asarray(kin.env.to_origin(jnp.asarray(pos, jnp.float32))), 0, atol=1e-6)


# The authors' CoppeliaSim scene (baxter_v2.ttt), world frame: the origin dummy (right
# S0 joint frame) and its quaternion (w, x, y, z), the goal cube, the arm's tip at q = 0,
# and the world ranges the authors' code draws a random goal from. docs/task.md.
SCENE_ORIGIN = np.array([0.96416, -0.53397, 1.05400])
SCENE_ORIGIN_QUAT = np.array([0.92388, 0.0, 0.0, -0.38268])
SCENE_GOAL = np.array([0.82248, -1.34230, 1.74535])
SCENE_TIP = np.array([1.69748, -1.26730, 1.24535])
SCENE_GOAL_RANGE = (np.array([1.1, -1.4, 1.6]), np.array([1.2, -1.2, 1.7]))


def test_task_numbers_follow_from_the_authors_scene():
    """The fixed goal, the goal box and the tip are the scene's world numbers in the
    origin frame, as docs/task.md derives them (numpy only)."""
    w, _, _, z = SCENE_ORIGIN_QUAT
    yaw = 2 * math.atan2(z, w)
    assert yaw == pytest.approx(-math.pi / 4, abs=1e-5)  # the URDF's yaw of the right arm mount
    to_origin = lambda p: (p - SCENE_ORIGIN) @ _rz(-math.pi / 4)  # noqa: E731  (R^T (p - o), rows as points)
    np.testing.assert_allclose(to_origin(SCENE_GOAL), br.FIXED_GOAL, atol=1e-5)
    tip = to_origin(SCENE_TIP)
    assert np.linalg.norm(tip - TIP_AT_ZERO) < 2e-4  # the right_hand flange ...
    assert np.linalg.norm(tip - (TIP_AT_ZERO + [0.025, 0, 0])) > 0.02  # ... not the gripper point
    low, high = (r - SCENE_ORIGIN for r in SCENE_GOAL_RANGE)  # world axes, about the origin
    np.testing.assert_allclose(br.GOAL_BOX_LOW, low, atol=5e-4)  # rounded to the millimetre
    np.testing.assert_allclose(br.GOAL_BOX_HIGH, high, atol=5e-4)


def test_fk_matches_urdf_and_c_mujoco(kin, tip_fn):
    rng = np.random.default_rng(0)
    qs = rng.uniform(URDF_LOW, URDF_HIGH, size=(N_TIP, 7))
    ref, _ = urdf_fk(qs)
    mjx_tip = np.asarray(tip_fn(jnp.asarray(qs, jnp.float32)))
    assert mjx_tip.shape == (N_TIP, 3)
    err = np.linalg.norm(mjx_tip - ref, axis=-1)
    assert err.max() < 1e-3, f"MJX tip vs URDF: max error {err.max():.2e} m"
    c = np.stack([c_tip(kin.env.mj_model, q) for q in qs])
    assert np.linalg.norm(c - ref, axis=-1).max() < 1e-5
    assert np.linalg.norm(c - mjx_tip, axis=-1).max() < 1e-3
    # The env's own step reports the same tip (uncontrolled joints are kept as set).
    for q in qs[:8]:
        s = kin.step(with_qpos(kin.state0, q), ZERO)
        np.testing.assert_allclose(np.asarray(s.obs[:3]), urdf_fk(q)[0], atol=1e-3)
        np.testing.assert_allclose(np.asarray(s.obs[3:]), q[CTRL], atol=1e-6)


# --------------------------------------------------------------------------------------
# Reward bands and termination
# --------------------------------------------------------------------------------------


def _unit(i):
    v = np.random.default_rng(i).normal(size=3)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize(
    "d, reward",
    [(0.0, 1.0), (0.05, 1.0), (0.0995, 1.0), (0.1005, -0.5), (0.3, -0.5), (0.4995, -0.5),
     (0.5005, -1.0), (1.0, -1.0), (1.4995, -1.0), (1.5005, -5.0), (3.0, -5.0)],
)
def test_reward_bands(kin, d, reward):
    tip = np.asarray(kin.state0.info["tip"], np.float64)
    goal = tip + d * _unit(int(d * 1e4))
    s = kin.step(with_goal(kin.state0, goal), ZERO)
    np.testing.assert_allclose(float(s.metrics["distance"]), d, atol=2e-6)
    assert float(s.reward) == reward
    success = reward == 1.0
    assert bool(s.info["terminated"]) == success
    assert not bool(s.info["truncated"])
    assert float(s.done) == float(success)
    assert float(s.metrics["success"]) == float(success)
    assert float(s.metrics["collision"]) == 0.0
    np.testing.assert_allclose(np.asarray(s.obs[:3]), tip, atol=1e-7)  # zero action: tip stays


def _goal_at_exact_distance(j, state, target):
    """A goal whose float32 env distance from the state's tip is exactly ``target``:
    offset along one axis, then nudged by ulps until the env reports that value."""
    target = np.float32(target)
    tip = np.asarray(j.step(state, ZERO).info["tip"])
    for axis, sign in itertools.product(range(3), (1.0, -1.0)):
        goal = tip.copy()
        goal[axis] = np.float32(tip[axis] + sign * float(target))
        for _ in range(8):
            dist = np.float32(j.step(with_goal(state, goal), ZERO).metrics["distance"])
            if dist == target:
                return goal
            away = (dist < target) == (sign > 0)
            goal[axis] = np.nextafter(goal[axis], np.float32(np.inf if away else -np.inf))
    pytest.skip(f"could not place a goal at exactly d = {target!r} in float32")


@pytest.mark.parametrize(
    "target, reward",
    [(np.nextafter(np.float32(0.1), np.float32(0)), 1.0), (np.float32(0.1), -0.5),
     (np.nextafter(np.float32(0.5), np.float32(0)), -0.5), (np.float32(0.5), -1.0),
     (np.float32(1.5), -1.0), (np.nextafter(np.float32(1.5), np.float32(2)), -5.0)],
    ids=["0.1-ulp", "0.1", "0.5-ulp", "0.5", "1.5", "1.5+ulp"],
)
def test_reward_band_edges_exact(kin, target, reward):
    """d < 0.1 succeeds; 0.1 <= d < 0.5 gives -0.5; 0.5 <= d <= 1.5 gives -1; d > 1.5, -5."""
    goal = _goal_at_exact_distance(kin, kin.state0, target)
    s = kin.step(with_goal(kin.state0, goal), ZERO)
    assert np.float32(s.metrics["distance"]) == np.float32(target)
    assert float(s.reward) == reward


def test_start_pose_is_collision_free(kin):
    s0 = kin.state0
    assert c_contacts(kin.env.mj_model, np.zeros(7)) == []
    assert float(s0.metrics["collision"]) == 0.0 and float(s0.reward) == 0.0 and float(s0.done) == 0.0
    s1 = kin.step(s0, ZERO)
    assert float(s1.reward) == -1.0  # d ~ 1.01 from the fixed goal, not -100
    assert float(s1.metrics["collision"]) == 0.0 and not bool(s1.info["terminated"])


def test_reset_start_pose_is_mjx_kinematics_of_the_start(kin, box):
    """reset() takes the start pose's kinematics and contacts from C MuJoCo (float64)
    instead of running MJX: they agree with MJX's float32 kinematics, every goal
    included, and a step from either state is bitwise the same."""
    env = box.env
    keys = jax.random.split(jax.random.PRNGKey(3), 4)
    s0 = box.reset(keys)
    full = jax.jit(jax.vmap(lambda d: mjx.collision(env.mjx_model, mjx.kinematics(env.mjx_model, d))))(s0.data)
    marker = env.mj_model.body("goal").id  # the mocap goal marker
    for name in ("site_xpos", "geom_xpos", "xpos", "xmat"):
        a, b = np.asarray(getattr(s0.data, name)), np.asarray(getattr(full, name))
        if name in ("xpos", "xmat"):
            a, b = np.delete(a, marker, axis=1), np.delete(b, marker, axis=1)
        if name == "geom_xpos":  # the goal marker's geoms move with the first step
            arm = [g for g in range(env.mj_model.ngeom) if env.mj_model.geom_bodyid[g] != marker]
            a, b = a[:, arm], b[:, arm]
        np.testing.assert_allclose(a, b, atol=3e-7, err_msg=name)
    tip = np.asarray(s0.info["tip"])
    np.testing.assert_allclose(tip, np.asarray(jax.vmap(env.tip)(full)), atol=3e-7)
    np.testing.assert_allclose(np.asarray(s0.obs[:, :3]), tip)
    np.testing.assert_allclose(np.asarray(s0.metrics["distance"]), np.linalg.norm(tip - np.asarray(s0.info["goal"]), axis=-1), rtol=1e-6)
    assert np.all(np.asarray(s0.metrics["collision"]) == 0.0)
    action = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (4, 3)), jnp.float32)
    a, b = box.step(s0, action), box.step(s0.replace(data=full), action)
    for x, y in zip(jax.tree.leaves((a.obs, a.reward, a.data.qpos, a.data.site_xpos, a.metrics)),
                    jax.tree.leaves((b.obs, b.reward, b.data.qpos, b.data.site_xpos, b.metrics))):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_collision_folded_into_torso(kin, folded_q):
    """Driven with actions into the deepest arm-torso pose the C search found."""
    s = drive(kin, kin.state0, folded_q)
    np.testing.assert_allclose(np.asarray(s.data.qpos)[CTRL], folded_q, atol=1e-6)
    assert float(np.linalg.norm(np.asarray(s.info["tip"]) - np.array(br.FIXED_GOAL))) >= 0.1
    assert float(s.metrics["collision"]) == 1.0
    assert float(s.reward) == -100.0
    assert bool(s.info["terminated"]) and not bool(s.info["truncated"]) and float(s.done) == 1.0
    assert float(s.metrics["success"]) == 0.0


def test_collision_penalty_is_minus_max_steps(quirk, folded_q):
    s = quirk.step(with_goal(with_qpos(quirk.state0, q7(folded_q)), FAR_GOAL), ZERO)
    assert float(s.metrics["collision"]) == 1.0 and float(s.reward) == -10.0


def test_success_takes_precedence_over_collision(kin, folded_q):
    s = kin.step(with_goal(with_qpos(kin.state0, q7(folded_q)), FAR_GOAL), ZERO)
    assert float(s.metrics["collision"]) == 1.0  # the pose does collide
    goal = np.asarray(s.info["tip"]) + np.array([0.03, -0.02, 0.04])
    s = kin.step(with_goal(with_qpos(kin.state0, q7(folded_q)), goal), ZERO)
    assert float(s.reward) == 1.0
    assert float(s.metrics["success"]) == 1.0 and float(s.metrics["collision"]) == 0.0
    assert bool(s.info["terminated"]) and float(s.done) == 1.0


def test_mjx_collision_matches_c_mujoco(kin):
    """The env's collision flag agrees with C MuJoCo on random j1, j2, j4 poses."""
    rng = np.random.default_rng(7)
    model = kin.env.mj_model
    n_hit = n_free = 0
    for j124 in rng.uniform(URDF_LOW[CTRL], URDF_HIGH[CTRL], size=(60, 3)):
        q = q7(j124)
        dmin = c_min_dist(model, q)
        if -2e-3 < dmin < 0:  # too close to contact to call
            continue
        s = kin.step(with_goal(with_qpos(kin.state0, q), FAR_GOAL), ZERO)
        assert float(s.metrics["collision"]) == float(dmin < 0), (j124, dmin)
        n_hit, n_free = n_hit + (dmin < 0), n_free + (dmin >= 0)
    assert n_hit >= 5 and n_free >= 5


def test_full_collision_set_adds_head_left_arm_floor(kin, full, search_grid, folded_q):
    """C search for a pose that only the `full` set collides, then both envs at it."""
    m_auth, m_full = kin.env.mj_model, full.env.mj_model
    extra = {g for g in range(m_full.ngeom) if m_full.geom_conaffinity[g] & 2}
    assert {m_full.geom(g).name for g in extra} >= {"floor", "head", "l_upper_shoulder"}
    best, best_d = None, 0.0
    for j124 in itertools.product(*search_grid):
        q = q7(j124)
        if c_contacts(m_auth, q):
            continue
        d = min((c[2] for c in c_contacts(m_full, q) if {c[0], c[1]} & extra), default=0.0)
        if d < best_d:
            best, best_d = q, d
    assert best is not None and best_d < -0.02, "no pose where only the full set collides"
    s_full = full.step(with_goal(with_qpos(full.state0, best), FAR_GOAL), ZERO)
    s_auth = kin.step(with_goal(with_qpos(kin.state0, best), FAR_GOAL), ZERO)
    assert float(s_full.metrics["collision"]) == 1.0 and float(s_full.reward) == -100.0
    assert float(s_auth.metrics["collision"]) == 0.0 and float(s_auth.reward) in (-0.5, -1.0, -5.0)
    # the full set keeps the authors' collisions, and the start pose stays free
    s = full.step(with_goal(with_qpos(full.state0, q7(folded_q)), FAR_GOAL), ZERO)
    assert float(s.metrics["collision"]) == 1.0
    assert float(full.step(full.state0, ZERO).metrics["collision"]) == 0.0


def test_fixed_goal_reachable_with_joints_1_2_4(kin):
    """Grid search over S0, S1, E1 (numpy FK + C MuJoCo contacts), then drive the env there."""
    lo, hi = URDF_LOW[CTRL], URDF_HIGH[CTRL]
    grid = np.stack(np.meshgrid(*[np.linspace(lo[i], hi[i], 25) for i in range(3)], indexing="ij"), -1)
    qs = np.zeros(grid.shape[:-1] + (7,))
    qs[..., CTRL] = grid
    tip, _ = urdf_fk(qs.reshape(-1, 7))
    d = np.linalg.norm(tip - np.array(br.FIXED_GOAL), axis=-1)
    order = np.argsort(d)
    sol = next((qs.reshape(-1, 7)[i] for i in order[:50]
                if d[i] < 0.1 and not c_contacts(kin.env.mj_model, qs.reshape(-1, 7)[i])), None)
    assert sol is not None, f"no collision-free grid pose within 0.1 m (best {d[order[0]]:.3f})"
    s = drive(kin, kin.state0, sol[CTRL])
    assert float(s.reward) == 1.0 and float(s.metrics["success"]) == 1.0
    assert bool(s.info["terminated"]) and not bool(s.info["truncated"])
    assert float(s.metrics["distance"]) < 0.1
    np.testing.assert_array_equal(np.asarray(s.data.qpos)[UNCTRL], 0.0)
    # the MJX collision check agrees that the pose is free
    far = kin.step(with_goal(s, FAR_GOAL), ZERO)
    assert float(far.metrics["collision"]) == 0.0


def test_time_limit_truncates_at_max_steps(kin):
    s = kin.state0
    for k in range(1, 101):
        s = kin.step(s, ZERO)
        assert int(s.info["step"]) == k
        assert not bool(s.info["terminated"])
        assert bool(s.info["truncated"]) == (k == 100)
        assert float(s.done) == float(k == 100)
        assert float(s.reward) == -1.0
    # success on the last step is a termination, not a truncation
    tip = np.asarray(kin.state0.info["tip"])
    s = kin.step(with_goal(with_step(kin.state0, 99), tip + 0.01), ZERO)
    assert bool(s.info["terminated"]) and not bool(s.info["truncated"]) and float(s.reward) == 1.0


def test_time_limit_quirk_runs_one_more_step(quirk):
    """max_steps=10 + quirk: 11 steps, the last one rewarded -1 whatever the band."""
    assert quirk.env.episode_limit == 11
    tip = np.asarray(quirk.state0.info["tip"])
    s = with_goal(quirk.state0, tip + np.array([0.0, 0.0, 0.3]))  # band -0.5
    rewards, dones = [], []
    for _ in range(11):
        s = quirk.step(s, ZERO)
        rewards.append(float(s.reward))
        dones.append(float(s.done))
    assert rewards == [-0.5] * 10 + [-1.0]
    assert dones == [0.0] * 10 + [1.0]
    assert bool(s.info["truncated"]) and not bool(s.info["terminated"]) and int(s.info["step"]) == 11
    far = quirk.step(with_step(with_goal(quirk.state0, tip + np.array([0.0, 0.0, 2.0])), 10), ZERO)
    assert float(far.reward) == -1.0 and bool(far.info["truncated"])  # band -5 replaced


# --------------------------------------------------------------------------------------
# Actions
# --------------------------------------------------------------------------------------


def test_action_is_clipped_and_scaled(kin):
    assert kin.env.action_scale == pytest.approx(SCALE)
    s = kin.step(kin.state0, jnp.full(3, 5.0, jnp.float32))
    q = np.asarray(s.data.qpos)
    np.testing.assert_allclose(q[CTRL], np.float32(SCALE), rtol=0, atol=2e-7)
    np.testing.assert_array_equal(q[UNCTRL], 0.0)
    np.testing.assert_allclose(np.asarray(s.obs[3:]), q[CTRL], atol=0)
    s = kin.step(kin.state0, jnp.full(3, -5.0, jnp.float32))
    np.testing.assert_allclose(np.asarray(s.data.qpos)[CTRL], [-SCALE, -SCALE, -0.05], atol=2e-7)
    a = np.array([0.5, -0.25, 0.1], np.float32)
    s = kin.step(kin.state0, jnp.asarray(a))
    np.testing.assert_allclose(np.asarray(s.data.qpos)[CTRL], [a[0] * SCALE, a[1] * SCALE, a[2] * SCALE], atol=2e-7)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_joints_clip_to_limits(kin, sign):
    s = kin.state0
    limit = (URDF_HIGH if sign > 0 else URDF_LOW)[CTRL]
    prev = np.zeros(3)
    for _ in range(25):
        s = kin.step(s, jnp.full(3, sign, jnp.float32))
        q = np.asarray(s.data.qpos)
        assert np.all(q[CTRL] >= URDF_LOW[CTRL] - 1e-6) and np.all(q[CTRL] <= URDF_HIGH[CTRL] + 1e-6)
        assert np.all(np.abs(q[CTRL] - prev) <= SCALE + 1e-6)
        np.testing.assert_array_equal(q[UNCTRL], 0.0)
        prev = q[CTRL]
    np.testing.assert_allclose(prev, limit, atol=1e-6)


# --------------------------------------------------------------------------------------
# Random goals, vmap, determinism
# --------------------------------------------------------------------------------------


def _unrotate(goal):
    """Origin-frame goal -> the authors' world-aligned offset u: Rz(-45°)."""
    c = s = math.sqrt(0.5)
    g = np.asarray(goal, float)
    return np.stack([c * g[..., 0] + s * g[..., 1], -s * g[..., 0] + c * g[..., 1], g[..., 2]], -1)


def test_box_goals_fill_the_cube(box):
    goals = np.asarray(jax.jit(jax.vmap(box.env.sample_goal))(jax.random.split(jax.random.PRNGKey(5), 4000)))
    u = _unrotate(goals)
    lo, hi = np.array([0.136, -0.866, 0.546]), np.array([0.236, -0.666, 0.646])
    assert np.all(u >= lo - 1e-6) and np.all(u <= hi + 1e-6)
    # uniform over the whole cube, not a corner of it
    assert np.all(u.min(0) < lo + 0.003) and np.all(u.max(0) > hi - 0.003)
    np.testing.assert_allclose(u.mean(0), (lo + hi) / 2, atol=0.003)
    # origin-frame corner bounds from the facts file (§5)
    assert np.all(goals[:, 0] >= 0.567 - 1e-3) and np.all(goals[:, 0] <= 0.779 + 1e-3)
    assert np.all(goals[:, 1] >= -0.516 - 1e-3) and np.all(goals[:, 1] <= -0.304 + 1e-3)


def test_vmap_box_reset_and_step(box):
    n = 20
    s = box.reset(jax.random.split(jax.random.PRNGKey(1), n))
    assert box.env.observation_size == 9
    assert s.obs.shape == (n, 9) and s.obs.dtype == jnp.float32
    for x in (s.reward, s.done, *s.metrics.values()):
        assert x.shape == (n,) and x.dtype == jnp.float32
    assert s.info["goal"].shape == (n, 3) and s.info["step"].dtype == jnp.int32
    assert s.info["terminated"].dtype == jnp.bool_ and s.info["truncated"].dtype == jnp.bool_
    goals = np.asarray(s.info["goal"])
    assert len(np.unique(goals, axis=0)) == n
    u = _unrotate(goals)
    assert np.all(u >= np.array([0.136, -0.866, 0.546]) - 1e-6) and np.all(u <= np.array([0.236, -0.666, 0.646]) + 1e-6)
    np.testing.assert_array_equal(np.asarray(s.obs[:, 3:6]), goals)
    np.testing.assert_allclose(np.asarray(s.obs[:, :3]), np.tile(TIP_AT_ZERO, (n, 1)), atol=1e-3)
    # the (drawn-only) goal marker sits at the goal, in world coordinates
    np.testing.assert_allclose(np.asarray(box.env.to_origin(s.data.mocap_pos[:, 0])), goals, atol=1e-5)
    d0 = np.asarray(s.metrics["distance"])
    np.testing.assert_allclose(d0, np.linalg.norm(goals - TIP_AT_ZERO, axis=-1), atol=1e-4)
    assert np.all((d0 > 0.60) & (d0 < 0.77))  # the box's corners lie 0.611-0.761 m from the start tip

    # a few random steps, each re-scored from scratch: numpy FK, C MuJoCo contacts, the task's rules
    model = box.env.mj_model
    keys = jax.random.split(jax.random.PRNGKey(2), 6)
    checked = 0
    for t, k in enumerate(keys):
        a = jax.random.uniform(k, (n, 3), minval=-1.5, maxval=1.5)
        s = box.step(s, a)
        obs, q = np.asarray(s.obs), np.asarray(s.data.qpos)
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(np.asarray(s.reward)))
        np.testing.assert_array_equal(np.asarray(s.info["step"]), t + 1)
        np.testing.assert_array_equal(obs[:, 3:6], goals)
        np.testing.assert_array_equal(obs[:, 6:], q[:, CTRL])
        np.testing.assert_array_equal(q[:, UNCTRL], 0.0)
        tips, _ = urdf_fk(q)
        np.testing.assert_allclose(obs[:, :3], tips, atol=1e-3)
        for i in range(n):
            d = np.linalg.norm(tips[i] - goals[i])
            dmin = c_min_dist(model, q[i])
            near_edge = min(abs(d - e) for e in (0.1, 0.5, 1.5)) < 1e-3 or -2e-3 < dmin < 0
            if near_edge:
                continue
            assert float(s.reward[i]) == ref_reward(d, dmin < 0, 100), (t, i, d, dmin)
            checked += 1
    assert checked >= 100


def _rollout(box, keys, perm=None, n_steps=4):
    """reset + n_steps random steps; world i gets action row i (or row perm[i])."""
    s = box.reset(keys)
    out = [s]
    for k in jax.random.split(jax.random.PRNGKey(9), n_steps):
        a = jax.random.uniform(k, (keys.shape[0], 3), minval=-1, maxval=1)
        s = box.step(s, a if perm is None else a[perm])
        out.append(s)
    return [jax.tree_util.tree_map(np.asarray, {"obs": x.obs, "reward": x.reward, "done": x.done,
                                                "metrics": x.metrics, "info": x.info, "qpos": x.data.qpos})
            for x in out]


def test_same_key_same_trajectory_bitwise(box, kin):
    keys = jax.random.split(jax.random.PRNGKey(11), 20)
    a, b = _rollout(box, keys), _rollout(box, keys)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(x, y)
    # a world's trajectory depends on its key and actions only, not on its batch slot
    perm = np.random.default_rng(0).permutation(20)
    c = _rollout(box, keys[perm], perm)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(c)):
        np.testing.assert_array_equal(x[perm], y)
    # different keys give different goals
    other = np.asarray(box.reset(jax.random.split(jax.random.PRNGKey(12), 20)).info["goal"])
    assert not np.any(np.all(other == a[0]["info"]["goal"], axis=-1))
    # the fixed goal ignores the key
    for seed in (0, 1, 123):
        np.testing.assert_array_equal(np.asarray(kin.reset(jax.random.PRNGKey(seed)).info["goal"]),
                                      np.asarray(br.FIXED_GOAL, np.float32))


# --------------------------------------------------------------------------------------
# Options
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides, words",
    [
        ({"step_mode": "physics"}, ["step_mode", "kinematic", "dynamic"]),
        ({"goal": "random"}, ["goal", "fixed", "box"]),
        ({"observation": "full"}, ["observation", "paper", "authors_code"]),
        ({"collision": "none"}, ["collision", "authors", "full"]),
        ({"goal": "box", "observation": "paper"}, ["goal", "box", "observation", "authors_code"]),
        ({"goal": "box"}, ["observation", "authors_code"]),
        ({"max_steps": 0}, ["max_steps"]),
        ({"time_limit_quirk": "yes"}, ["time_limit_quirk"]),
        ({"collision_check": "sometimes"}, ["collision_check", "every_substep", "final_pose"]),
        ({"action_scale": 0.0}, ["action_scale", "> 0.0"]),
        ({"substeps": 0}, ["substeps", ">= 1"]),
        ({"joint_speed_limit": -1.5}, ["joint_speed_limit", "> 0.0"]),
        ({"speed": 1.0}, ["speed", "joint_speed_limit"]),
    ],
)
def test_bad_options_raise(overrides, words):
    with pytest.raises(ValueError) as err:
        envs.make("baxter_reach", **overrides)
    for w in words:
        assert w in str(err.value), (w, str(err.value))


def test_options_from_the_config_reach_every_consumer(tmp_path):
    """env.action_scale, env.substeps and env.joint_speed_limit, set in a config, reach
    the MJX env, the Gymnasium env, the actors file and the numpy export."""
    import dataclasses

    from apfjax import config
    from apfjax.policies import actors, export
    from apfjax.training.train import make_env
    from envs.gym import BaxterReachEnv

    scale = math.pi / 32
    cfg = config.load(None, {"env.action_scale": scale, "env.substeps": 3, "env.joint_speed_limit": 1.0,
                             "env.step_mode": "dynamic"})
    env = make_env(cfg)
    assert env.options == cfg.env and (env.action_scale, env.substeps, env.joint_speed_limit) == (scale, 3, 1.0)
    gym_env = BaxterReachEnv(dataclasses.replace(cfg.env, step_mode="kinematic"))
    gym_env.reset(seed=0)
    gym_env.step(np.array([1.0, -0.5, 0.0], np.float32))
    np.testing.assert_allclose(gym_env.data.qpos[CTRL], [scale, -scale / 2, 0.0], atol=1e-7)
    actors.write(str(tmp_path), cfg, cfg.agents, 1, None, (), 0, 6, 3)
    meta = actors.read_meta(str(tmp_path))
    assert actors.env_options(meta) == cfg.env
    text = export.readme(meta, "ddpg", 0, str(tmp_path))
    assert "0.15 s" in text and "1 rad/s" in text and f"a·{scale!r}" in text and "π/16" not in text
    model = br.load_model()
    source = export.module_source(model, actors.env_options(meta), br.FIXED_GOAL)
    namespace: dict = {"__file__": str(tmp_path / export.MODULE)}
    exec(compile(source, export.MODULE, "exec"), namespace)
    np.testing.assert_allclose(namespace["joint_targets"](np.zeros(7), [1.0, 0.0, 0.0])[0], scale)


def test_unknown_env_name():
    with pytest.raises(ValueError, match="baxter_reach"):
        envs.make("no_such_env")


# --------------------------------------------------------------------------------------
# Dynamic mode
# --------------------------------------------------------------------------------------


def test_dynamic_mode_tracks_target(dyn):
    env = dyn.env
    assert env.substeps * env.mj_model.opt.timestep == pytest.approx(0.35)
    a = np.array([0.8, -0.6, 1.0], np.float32)
    s = dyn.state0
    prev = np.zeros(7)
    for _ in range(4):
        s = dyn.step(s, jnp.asarray(a))
        q = np.asarray(s.data.qpos)
        delta = q[CTRL] - prev[CTRL]
        assert np.all(np.sign(delta) == np.sign(a)), delta
        assert np.all(np.abs(delta) >= 0.5 * np.abs(a) * SCALE), delta  # moves most of the way
        assert np.all(np.abs(delta) <= SCALE + 0.01), delta
        assert np.all(np.abs(delta) <= env.joint_speed_limit * 0.35 + 1e-6)
        assert np.all(np.abs(q[UNCTRL]) < 0.02), q
        assert np.all(np.isfinite(np.asarray(s.obs)))
        np.testing.assert_allclose(np.asarray(s.obs[3:]), q[CTRL], atol=1e-6)
        assert float(s.reward) == ref_reward(float(s.metrics["distance"]), False, 100)
        prev = q
    # a zero action holds the pose
    s2 = dyn.step(s, ZERO)
    np.testing.assert_allclose(np.asarray(s2.data.qpos), np.asarray(s.data.qpos), atol=5e-3)


def test_dynamic_tip_matches_final_joints(dyn):
    """The tip (obs[:3], distance, reward) and contacts describe the pose after the
    last substep's integration, the same pose as qpos / obs[3:]."""
    s = dyn.state0
    for _ in range(3):
        s = dyn.step(s, jnp.asarray([0.8, -0.6, 1.0], jnp.float32))
        q = np.asarray(s.data.qpos, np.float64)
        np.testing.assert_allclose(np.asarray(s.obs[:3]), urdf_fk(q)[0], atol=1e-3)


# --------------------------------------------------------------------------------------
# The MJX speed patch (envs/_mjx_patches.py)
# --------------------------------------------------------------------------------------


def test_mjx_patch_matches_mjx(kin):
    """The patched quaternion is bitwise MJX's; whole kinematics agrees to float32
    rounding (XLA fuses the program around it differently, so the last bit can move)."""
    from envs import _mjx_patches

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(64, 3)).astype(np.float32)
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(-7, 7, size=64).astype(np.float32)
    ours = jax.jit(jax.vmap(_mjx_patches.concat_axis_angle_to_quat))(axes, angles)
    theirs = jax.jit(jax.vmap(_mjx_patches.original_axis_angle_to_quat()))(axes, angles)
    np.testing.assert_array_equal(np.asarray(ours), np.asarray(theirs))

    qs = jnp.asarray(rng.uniform(URDF_LOW, URDF_HIGH, size=(8, 7)), jnp.float32)
    data0, model = kin.state0.data, kin.env.mjx_model

    from mujoco.mjx._src import math as mjx_math

    assert mjx_math.axis_angle_to_quat is _mjx_patches.axis_angle_to_quat  # installed by `import envs`

    def kinematics_with(quat_fn):  # traced anew each time (a fresh lambda: no jit cache hit)
        mjx_math.axis_angle_to_quat = quat_fn
        try:
            return jax.jit(jax.vmap(lambda q: br.mjx.kinematics(model, data0.replace(qpos=q))))(qs)
        finally:
            _mjx_patches.install()

    unpatched = kinematics_with(_mjx_patches.original_axis_angle_to_quat())
    patched = kinematics_with(_mjx_patches.concat_axis_angle_to_quat)  # what a GPU runs
    for name in ("xpos", "xquat", "xmat", "site_xpos", "geom_xpos", "geom_xmat"):
        a, b = np.asarray(getattr(patched, name)), np.asarray(getattr(unpatched, name))
        np.testing.assert_allclose(a, b, rtol=0, atol=5e-7, err_msg=name)
        assert np.mean(a == b) > 0.9, name  # almost every value bitwise equal
