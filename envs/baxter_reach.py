"""Baxter right-arm reaching task as pure, vmappable JAX functions on MJX.

Positions are in the *origin* frame: the right S0 joint frame at q = 0. The episode
never resets itself: after ``done`` the caller resets, so ``State.obs`` of the last
step is always the true final observation.

Conventions follow Brax / MuJoCo Playground: ``reset(rng) -> State`` and
``step(state, action) -> State``; ``State.done`` is a float (1.0 when terminated or
truncated); ``info['terminated']`` and ``info['truncated']`` keep the two apart.
"""

from __future__ import annotations

import functools
import math
import os
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from envs._xla import import_mjx
from envs import options as env_options
from envs.options import COLLISIONS, EnvOptions

mjx = import_mjx()

XML_PATH = os.path.join(os.path.dirname(__file__), "assets", "baxter.xml")


# Joints 1, 2 and 4 of the right arm (S0, S1, E1) are the controlled ones.
CONTROLLED_JOINTS = (0, 1, 3)
# The scene's default goal (the authors' scene), origin frame, m.
FIXED_GOAL = (0.4714011, -0.67175252, 0.69134952)
# The authors' random goal: u ~ U(box) in world-aligned axes, rotated +45° about z.
GOAL_BOX_LOW = (0.136, -0.866, 0.546)
GOAL_BOX_HIGH = (0.236, -0.666, 0.646)
SUCCESS_RADIUS = 0.1  # m
ARM_GEOM_PREFIX = "r_"


@struct.dataclass
class State:
    """One world's state. Leading batch axes appear when vmapped.

    data:    mjx.Data of the scene.
    obs:     (observation_size,) float32.
    reward:  () float32, environment reward of the last step.
    done:    () float32, 1.0 once terminated or truncated.
    metrics: ``distance`` (m), ``success`` and ``collision`` (0/1 floats).
    info:    ``terminated``/``truncated`` (bool), ``goal`` (3,) origin frame,
             ``step`` (int32, steps taken), ``tip`` (3,) origin frame.
    """

    data: Any
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict = struct.field(default_factory=dict)
    info: dict = struct.field(default_factory=dict)

    @property
    def pipeline_state(self):
        """Brax's name for the simulator data."""
        return self.data


def _choice(name: str, value, allowed) -> None:
    if value not in allowed:
        raise ValueError(f"{name}={value!r} is not allowed; allowed values: {list(allowed)}")


def load_model(collision: str = "authors", step_mode: str = "kinematic") -> mujoco.MjModel:
    """The scene as a C MuJoCo model, with the collision set of ``collision`` enabled."""
    _choice("collision", collision, COLLISIONS)
    model = mujoco.MjModel.from_xml_path(XML_PATH)
    if collision == "full":
        for g in range(model.ngeom):
            if model.geom(g).name.startswith(ARM_GEOM_PREFIX):
                model.geom_contype[g] |= 2
    if step_mode == "kinematic":
        # No physics runs in this mode; dropping actuators keeps Data small.
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION
    return model


def _origin_frame(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and rotation (3, 3) of the origin site. It sits on a fixed
    body, so one kinematics pass at q = 0 gives it for good."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    site = model.site("origin").id
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


def _start_pose(model: mujoco.MjModel, tip_site: int, origin_pos: np.ndarray, origin_rot: np.ndarray):
    """The start pose (all joints at 0) as an ``mjx.Data`` whose kinematics and
    contacts C MuJoCo computed in float64, and its tip (3,) float32 in the origin
    frame. The goal marker sits at the scene's default goal: ``reset`` moves its
    ``mocap_pos``, and the first step's kinematics moves the marker's body with it."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_collision(model, data)
    tip = (data.site_xpos[tip_site] - origin_pos) @ origin_rot
    return mjx.put_data(model, data), jnp.asarray(tip, jnp.float32)


# Data arrays that carry over from one physics step to the next (with ``time``).
CARRIED_FIELDS = ("qpos", "qvel", "act", "qacc_warmstart", "ctrl", "mocap_pos", "mocap_quat")

# The poses mjx.kinematics writes, all that collision detection reads.
_POSE_FIELDS = ("xpos", "xquat", "xmat", "xipos", "ximat", "xanchor", "xaxis", "geom_xpos", "geom_xmat",
                "site_xpos", "site_xmat")


def _contact_dist(data) -> jax.Array:
    impl = getattr(data, "_impl", data)
    return impl.contact.dist


class BaxterReach:
    """The reaching task. Options: an ``EnvOptions`` (``envs/options.py``: each field's
    allowed values, bounds and meaning; defaults = the paper's text) and/or keyword
    overrides of its fields, e.g. ``BaxterReach(step_mode="dynamic")``:

    step_mode:  "kinematic" (set the joints, then FK + collision) or "dynamic"
                (position servos track the target through ``substeps`` physics steps).
    goal:       "fixed" (scene default) or "box" (the authors' per-episode random goal).
    observation:"paper" (tip xyz, j1, j2, j4) or "authors_code" (tip, goal, j1, j2, j4).
    collision:  "authors" (right arm vs torso, pedestal, base) or "full" (adds head,
                left arm and floor).
    max_steps:  time limit in steps; also the collision penalty is -max_steps.
    time_limit_quirk: the authors ran max_steps + 1 steps and gave -1 on the last one.
    action_scale: joint delta per unit action, rad (pi/16).
    substeps, joint_speed_limit: dynamic mode only; 7 x 0.05 s = 0.35 s per RL step,
                setpoints move at most ``joint_speed_limit`` rad/s (1.5, joints 1-4).
    collision_check: dynamic mode only: "every_substep" (contacts on every substep's
                pose and the final one) or "final_pose" (only the pose after the last
                substep, as the authors' code). Kinematic mode ignores it.

    A bad option raises ``ValueError`` in one line naming it and what is allowed.
    """

    def __init__(self, options: EnvOptions | None = None, **overrides):
        self.options = opts = env_options.resolve(options, **overrides)
        step_mode, collision = opts.step_mode, opts.collision
        self.step_mode, self.goal, self.observation = step_mode, opts.goal, opts.observation
        self.collision, self.max_steps = collision, opts.max_steps
        self.time_limit_quirk = opts.time_limit_quirk
        self.action_scale, self.substeps = float(opts.action_scale), opts.substeps
        self.joint_speed_limit = float(opts.joint_speed_limit)
        self.collision_check = opts.collision_check

        self.mj_model = load_model(collision, step_mode)
        self.mjx_model = mjx.put_model(self.mj_model)
        if step_mode == "dynamic":
            # Physics without contact constraints: see ``_dynamic``.
            physics = load_model(collision, step_mode)
            physics.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
            self._physics_model = mjx.put_model(physics)
            self._physics_data0 = mjx.make_data(self._physics_model)
        self._data0 = mjx.make_data(self.mjx_model)
        origin_pos, origin_rot = _origin_frame(self.mj_model)
        self.origin_pos = jnp.asarray(origin_pos, jnp.float32)
        self.origin_rot = jnp.asarray(origin_rot, jnp.float32)
        self._tip_site = self.mj_model.site("tip").id
        self._start, self._start_tip = _start_pose(self.mj_model, self._tip_site, origin_pos, origin_rot)
        self._ctrl = jnp.asarray(CONTROLLED_JOINTS)
        self.joint_low = jnp.asarray(self.mj_model.jnt_range[:, 0], jnp.float32)
        self.joint_high = jnp.asarray(self.mj_model.jnt_range[:, 1], jnp.float32)

    # ------------------------------------------------------------------ sizes
    @property
    def observation_size(self) -> int:
        return 6 if self.observation == "paper" else 9

    @property
    def action_size(self) -> int:
        return len(CONTROLLED_JOINTS)

    @property
    def episode_limit(self) -> int:
        """Steps before truncation (max_steps, or max_steps + 1 with the quirk)."""
        return self.max_steps + int(self.time_limit_quirk)

    # ------------------------------------------------------------------ frames
    def to_origin(self, world_pos: jax.Array) -> jax.Array:
        """World (..., 3) -> origin frame (..., 3), m."""
        return (world_pos - self.origin_pos) @ self.origin_rot

    def to_world(self, origin_pos: jax.Array) -> jax.Array:
        """Origin frame (..., 3) -> world (..., 3), m."""
        return origin_pos @ self.origin_rot.T + self.origin_pos

    def sample_goal(self, rng: jax.Array) -> jax.Array:
        """Goal (3,) in the origin frame: the fixed one, or a draw from the box."""
        if self.goal == "fixed":
            return jnp.asarray(FIXED_GOAL, jnp.float32)
        u = jax.random.uniform(rng, (3,), minval=jnp.asarray(GOAL_BOX_LOW), maxval=jnp.asarray(GOAL_BOX_HIGH))
        c = s = math.sqrt(0.5)  # Rz(+45°)
        return jnp.stack([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]]).astype(jnp.float32)

    # ------------------------------------------------------------------ API
    def reset(self, rng: jax.Array) -> State:
        """Start pose (all seven joints at 0) and a goal drawn with ``rng``."""
        goal = self.sample_goal(rng)
        # Every episode starts in the same pose, so its kinematics and contacts are
        # constants (``_start_pose``); only the goal marker moves. Keeping MJX's
        # kinematics out of reset halves the kinematics code a training program compiles.
        data = self._start.replace(mocap_pos=self.to_world(goal)[None])
        tip = self._start_tip
        distance = jnp.linalg.norm(tip - goal)
        zero = jnp.zeros((), jnp.float32)
        return State(
            data=data,
            obs=self._observe(tip, goal, data.qpos),
            reward=zero,
            done=zero,
            metrics={"distance": distance, "success": zero, "collision": zero},
            info={
                "terminated": jnp.zeros((), bool),
                "truncated": jnp.zeros((), bool),
                "goal": goal,
                "step": jnp.zeros((), jnp.int32),
                "tip": tip,
            },
        )

    def step(self, state: State, action: jax.Array) -> State:
        """Apply ``action`` in [-1, 1]^3 (clipped) and score the new pose.

        The controlled joints' target is clip(q + action * action_scale, limits).
        Checks, in order: success (d < 0.1 m: +1, terminated), collision
        (-max_steps, terminated), distance bands (-5 / -1 / -0.5), time limit
        (truncated, not terminated).
        """
        action = jnp.clip(action, -1.0, 1.0)
        qpos = state.data.qpos
        low, high = self.joint_low[self._ctrl], self.joint_high[self._ctrl]
        target = jnp.clip(qpos[self._ctrl] + action * self.action_scale, low, high)
        if self.step_mode == "kinematic":
            data, collided = self._kinematic(state.data, target)
        else:
            data, collided = self._dynamic(state.data, target)

        goal = state.info["goal"]
        tip = self.tip(data)
        distance = jnp.linalg.norm(tip - goal)
        success = distance < SUCCESS_RADIUS
        collision = collided & ~success
        band = jnp.where(distance > 1.5, -5.0, jnp.where(distance >= 0.5, -1.0, -0.5))
        reward = jnp.where(success, 1.0, jnp.where(collision, -float(self.max_steps), band))
        terminated = success | collision
        step = state.info["step"] + 1
        truncated = (step >= self.episode_limit) & ~terminated
        if self.time_limit_quirk:
            reward = jnp.where(truncated, -1.0, reward)
        info = dict(state.info, terminated=terminated, truncated=truncated, step=step, tip=tip)
        metrics = {
            "distance": distance,
            "success": success.astype(jnp.float32),
            "collision": collision.astype(jnp.float32),
        }
        return state.replace(
            data=data,
            obs=self._observe(tip, goal, data.qpos),
            reward=reward.astype(jnp.float32),
            done=(terminated | truncated).astype(jnp.float32),
            metrics=metrics,
            info=info,
        )

    # ------------------------------------------------------------------ internals
    def tip(self, data) -> jax.Array:
        """Tip (right_hand flange) position (3,) in the origin frame, m."""
        return self.to_origin(data.site_xpos[self._tip_site])

    def _observe(self, tip, goal, qpos) -> jax.Array:
        joints = qpos[self._ctrl]
        parts = (tip, joints) if self.observation == "paper" else (tip, goal, joints)
        return jnp.concatenate(parts).astype(jnp.float32)

    def _collided(self, data) -> jax.Array:
        dist = _contact_dist(data)
        return jnp.any(dist < 0) if dist.size else jnp.zeros((), bool)

    def _kinematic(self, data, target):
        qpos = data.qpos.at[self._ctrl].set(target, indices_are_sorted=True, unique_indices=True)
        data = data.replace(qpos=qpos, qvel=jnp.zeros_like(data.qvel))
        data = mjx.collision(self.mjx_model, mjx.kinematics(self.mjx_model, data))
        return data, self._collided(data)

    def _dynamic(self, data, target):
        """Position servos track ``target`` for ``substeps`` physics steps.

        The collision verdict covers every substep's pose and the final one
        (``collision_check="every_substep"``), or only the final pose ("final_pose",
        which skips the per-substep contact computation).

        Contacts are detected but not resolved: the physics runs
        without contact constraints, and the scene's contacts are computed from the
        poses it produces. Until the arm first penetrates an obstacle, MuJoCo's contact
        constraints exert no force, so the motion is the same; from then on the episode
        ends anyway, and only the rest of that RL step's motion differs (the arm moves
        on through the obstacle). The contact rows (120 potential contacts, about 480
        constraint rows against 7 for the joint limits) were nearly all of the cost of
        a physics step."""
        dt = float(self.mj_model.opt.timestep)
        max_move = self.joint_speed_limit * dt
        goal_ctrl = jnp.zeros(self.mj_model.nu, jnp.float32).at[self._ctrl].set(
            target, indices_are_sorted=True, unique_indices=True)
        carried = {k: getattr(data, k) for k in ("time",) + CARRIED_FIELDS}
        every_substep = self.collision_check == "every_substep"

        def substep(carry, _):
            physics, setpoint, collided = carry
            # The setpoint walks toward the target at the joint speed limit, as
            # CoppeliaSim's position loop with a max velocity does.
            setpoint = setpoint + jnp.clip(goal_ctrl - setpoint, -max_move, max_move)
            physics = mjx.step(self._physics_model, physics.replace(ctrl=setpoint))
            if every_substep:
                # mjx.step computes the kinematics before it integrates: its poses are
                # the ones this substep started from, where the contacts are checked.
                # The first is the last step's final pose, checked already.
                posed = data.replace(**{k: getattr(physics, k) for k in _POSE_FIELDS})
                collided = collided | self._collided(mjx.collision(self.mjx_model, posed))
            return (physics, setpoint, collided), None

        start = data.qpos[: self.mj_model.nu]
        physics = self._physics_data0.replace(**carried)
        (physics, _, collided), _ = jax.lax.scan(
            substep, (physics, start, jnp.zeros((), bool)), None, length=self.substeps
        )
        # Bring the poses and contacts up to the final qpos, and check that pose.
        data = data.replace(**{k: getattr(physics, k) for k in ("time",) + CARRIED_FIELDS})
        data = mjx.collision(self.mjx_model, mjx.kinematics(self.mjx_model, data))
        return data, collided | self._collided(data)


@functools.lru_cache(maxsize=1)
def _fk_model():
    model = load_model("authors", "kinematic")
    # Concrete arrays even when first called while tracing: a cached tracer would
    # leak into every later trace.
    with jax.ensure_compile_time_eval():
        mx = mjx.put_model(model)
        origin_pos, origin_rot = _origin_frame(model)
        return mx, mjx.make_data(mx), jnp.asarray(origin_pos), jnp.asarray(origin_rot), model.site("tip").id


def tip_position(q7: jax.Array) -> jax.Array:
    """Tip position in the origin frame for seven right-arm joint angles.

    q7: (..., 7) rad, joints S0, S1, E0, E1, W0, W1, W2. Returns (..., 3) in m.
    Computed by MJX forward kinematics on the project's MJCF (jittable).
    """
    mx, data0, origin_pos, origin_rot, site = _fk_model()
    q7 = jnp.asarray(q7, jnp.float32)

    def one(q):
        data = mjx.kinematics(mx, data0.replace(qpos=q))
        return (data.site_xpos[site] - origin_pos) @ origin_rot

    flat = q7.reshape(-1, 7)
    return jax.vmap(one)(flat).reshape(q7.shape[:-1] + (3,))
