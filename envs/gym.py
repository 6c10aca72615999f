"""The reaching task as a Gymnasium env on C MuJoCo (``pip install 'apfjax[gym]'``).

``BaxterReachEnv`` loads the same MJCF and scores a step by the same rules as the MJX
env ``envs.baxter_reach.BaxterReach`` (reward bands, success radius, collision penalty,
termination, truncation at the time limit), one world on the CPU, for tools that speak
Gymnasium (Stable-Baselines3 and the like).

Joint angles are kept in float32 and moved by the MJX env's float32 rule, so the two
envs take the same poses; kinematics and collision run in C MuJoCo's float64, and the
observation is cast to float32. Both step modes are supported: ``kinematic`` (set the
joints, then FK + collision; matches the MJX env to float32 rounding) and ``dynamic``
(position servos through ``substeps`` physics steps, the same setpoint rule; C MuJoCo
and MJX integrate in different precision, so poses agree closely, not to the last bit).
"""

from __future__ import annotations

import math

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from envs import options as env_options
from envs.baxter_reach import (
    CARRIED_FIELDS, CONTROLLED_JOINTS, FIXED_GOAL, GOAL_BOX_HIGH, GOAL_BOX_LOW, SUCCESS_RADIUS, _origin_frame, load_model,
)
from envs.options import EnvOptions


class BaxterReachEnv(gymnasium.Env):
    """Options as ``envs.baxter_reach.BaxterReach``: an ``EnvOptions`` and/or keyword
    overrides of its fields. ``reset(options={"goal": xyz})``
    sets the episode's goal (origin frame, m); otherwise goal="fixed" uses the scene's
    goal and goal="box" draws one from the box with the env's ``np_random``.

    Observation (6,) or (9,) float32: tip xyz (origin frame, m), [goal xyz,] q[S0],
    q[S1], q[E1] (rad). Action (3,) float32 in [-1, 1]: joint deltas of S0, S1, E1 in
    units of ``action_scale`` rad. ``info``: distance (m), success, collision, step, tip, goal.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, options: EnvOptions | None = None, render_mode: str | None = None, **overrides):
        self.options = opts = env_options.resolve(options, **overrides)
        step_mode, goal, observation, collision = opts.step_mode, opts.goal, opts.observation, opts.collision
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}; allowed values: [None, 'rgb_array']")
        self.step_mode, self.goal_mode, self.observation = step_mode, goal, observation
        self.max_steps, self.time_limit_quirk = opts.max_steps, opts.time_limit_quirk
        self.action_scale, self.substeps = np.float32(opts.action_scale), opts.substeps
        self.joint_speed_limit = float(opts.joint_speed_limit)
        self.collision_check = opts.collision_check
        self.render_mode = render_mode
        self.model = load_model(collision, step_mode)
        self.data = mujoco.MjData(self.model)
        if step_mode == "dynamic":
            # as the MJX env: physics without contact constraints, contacts detected
            # on the scene model (``BaxterReach._dynamic``)
            self._physics = load_model(collision, step_mode)
            self._physics.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
            self._physics_data = mujoco.MjData(self._physics)
        origin_pos, origin_rot = _origin_frame(self.model)
        self._origin_pos, self._origin_rot = origin_pos, origin_rot
        self._tip = self.model.site("tip").id
        self._ctrl = np.asarray(CONTROLLED_JOINTS)
        self._low = self.model.jnt_range[:, 0].astype(np.float32)
        self._high = self.model.jnt_range[:, 1].astype(np.float32)
        n_obs = 6 if observation == "paper" else 9
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (len(CONTROLLED_JOINTS),), np.float32)
        self._renderer = None
        self._q = np.zeros(self.model.nq, np.float32)
        self._goal = np.asarray(FIXED_GOAL, np.float32)
        self._steps = 0

    @property
    def episode_limit(self) -> int:
        return self.max_steps + int(self.time_limit_quirk)

    # ------------------------------------------------------------------ helpers
    def _tip_pos(self) -> np.ndarray:
        return ((self.data.site_xpos[self._tip] - self._origin_pos) @ self._origin_rot).astype(np.float32)

    def _observe(self, tip) -> np.ndarray:
        joints = self._q[self._ctrl]
        parts = (tip, joints) if self.observation == "paper" else (tip, self._goal, joints)
        return np.concatenate(parts).astype(np.float32)

    def _collided(self) -> bool:
        n = self.data.ncon
        return bool(n and np.any(self.data.contact.dist[:n] < 0))

    def _pose(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)

    def sample_goal(self) -> np.ndarray:
        if self.goal_mode == "fixed":
            return np.asarray(FIXED_GOAL, np.float32)
        u = self.np_random.uniform(GOAL_BOX_LOW, GOAL_BOX_HIGH)
        c = s = math.sqrt(0.5)  # Rz(+45°)
        return np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]], np.float32)

    # ------------------------------------------------------------------ API
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        goal = (options or {}).get("goal")
        self._goal = self.sample_goal() if goal is None else np.asarray(goal, np.float32).reshape(3)
        mujoco.mj_resetData(self.model, self.data)
        self._q = self.data.qpos.astype(np.float32)
        self.data.mocap_pos[0] = self._goal @ self._origin_rot.T + self._origin_pos
        self._pose()
        self._steps = 0
        tip = self._tip_pos()
        distance = float(np.linalg.norm(tip - self._goal))
        info = {"distance": distance, "success": False, "collision": False, "step": 0, "tip": tip,
                "goal": self._goal.copy()}
        return self._observe(tip), info

    def step(self, action):
        action = np.clip(np.asarray(action, np.float32), np.float32(-1.0), np.float32(1.0))
        ctrl = self._ctrl
        target = np.clip(self._q[ctrl] + action * self.action_scale, self._low[ctrl], self._high[ctrl])
        if self.step_mode == "kinematic":
            self._q = self._q.copy()
            self._q[ctrl] = target
            self.data.qpos[:] = self._q
            self.data.qvel[:] = 0.0
            self._pose()
            collided = self._collided()
        else:
            collided = self._dynamic(target.astype(np.float64))
        tip = self._tip_pos()
        distance = float(np.linalg.norm(tip - self._goal))
        success = distance < SUCCESS_RADIUS
        collision = collided and not success
        band = -5.0 if distance > 1.5 else (-1.0 if distance >= 0.5 else -0.5)
        reward = 1.0 if success else (-float(self.max_steps) if collision else band)
        terminated = success or collision
        self._steps += 1
        truncated = self._steps >= self.episode_limit and not terminated
        if self.time_limit_quirk and truncated:
            reward = -1.0
        info = {"distance": distance, "success": success, "collision": collision, "step": self._steps,
                "tip": tip, "goal": self._goal.copy()}
        return self._observe(tip), float(reward), terminated, truncated, info

    def _dynamic(self, target) -> bool:
        max_move = self.joint_speed_limit * self.model.opt.timestep
        goal_ctrl = np.zeros(self.model.nu)
        goal_ctrl[self._ctrl] = target
        setpoint = self.data.qpos[: self.model.nu].copy()
        physics = self._physics_data
        for name in CARRIED_FIELDS:
            getattr(physics, name)[...] = getattr(self.data, name)
        physics.time = self.data.time
        collided = False
        for _ in range(self.substeps):
            if self.collision_check == "every_substep":
                # the pose this substep starts from, as the MJX env checks it
                self.data.qpos[:] = physics.qpos
                self._pose()
                collided |= self._collided()
            setpoint = setpoint + np.clip(goal_ctrl - setpoint, -max_move, max_move)
            physics.ctrl[:] = setpoint
            mujoco.mj_step(self._physics, physics)
        for name in CARRIED_FIELDS:
            getattr(self.data, name)[...] = getattr(physics, name)
        self.data.time = physics.time
        self._pose()
        self._q = self.data.qpos.astype(np.float32)
        return collided or self._collided()

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 240, 320)
        self._renderer.update_scene(self.data)
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
