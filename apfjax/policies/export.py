"""Export one run's greedy policy for a robot: plain weights, a numpy-only module, a README.

``export(run_dir, out_dir, agent, seed)`` (``seed``: a seed id) writes into ``out_dir``:

  actor.npz         kernel ``w{i}`` (in, out) and bias ``b{i}`` (out,) of layer i,
                    float32; ReLU between layers, tanh after the last
  baxter_policy.py  numpy only: ``act(obs)``, ``tip_position(q7)``, ``observation``,
                    ``joint_targets``; the forward kinematics are the MJCF's arm chain
                    (body poses, joint axes, the tip site) written out as numbers
  README.md         how a 7-joint reading becomes an observation and an action
                    becomes joint targets
"""

from __future__ import annotations

import math
import os
import textwrap

import numpy as np

from apfjax.policies import actors as policy
from apfjax.io_utils import atomic_path, write_json, write_text

MODULE = "baxter_policy.py"
WEIGHTS = "actor.npz"
FILES = (WEIGHTS, MODULE, "README.md", "policy.json")  # what ``export`` writes


def plain_layers_sized(params: dict, obs_size: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(kernel (in, out), bias (out,)) per layer; ``obs_size`` = the first layer's input size."""
    out, n_in = [], obs_size
    for w in policy.layers(params):
        out.append((np.asarray(w[:n_in], np.float32), np.asarray(w[n_in], np.float32)))
        n_in = w.shape[1]
    return out


def arm_chain(model) -> dict:
    """The right arm's kinematic chain from the ``origin`` site to the ``tip`` site, as
    numbers: per body (parent to child) its pose in the parent, and its hinge joint.

    Returns {"start": (pos (3,), rot (3, 3)) of the first chain body's parent in the
    origin frame, "bodies": [{pos, rot, joint, axis, anchor, ref}], "tip": pos (3,)}."""
    import mujoco

    def rot(quat):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, np.asarray(quat, np.float64))
        return m.reshape(3, 3)

    origin, tip = model.site("origin"), model.site("tip")
    top = int(model.site_bodyid[origin.id])
    chain, b = [], int(model.site_bodyid[tip.id])
    while b != top:
        if b == 0:
            raise ValueError("the tip site is not below the origin site's body in the MJCF")
        chain.append(b)
        b = int(model.body_parentid[b])
    chain.reverse()
    r_site = rot(model.site_quat[origin.id])
    start_rot = r_site.T  # parent (mount) frame in the origin frame
    start_pos = -r_site.T @ model.site_pos[origin.id]
    bodies = []
    for b in chain:
        joints = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        if len(joints) > 1 or any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in joints):
            raise ValueError(f"body {model.body(b).name!r}: the exported FK supports one hinge joint per body")
        entry = {"name": model.body(b).name, "pos": model.body_pos[b].copy(), "rot": rot(model.body_quat[b]),
                 "joint": -1, "axis": np.zeros(3), "anchor": np.zeros(3), "ref": 0.0}
        if joints:
            j = joints[0]
            entry.update(joint=int(model.jnt_qposadr[j]), axis=model.jnt_axis[j].copy(),
                         anchor=model.jnt_pos[j].copy(), ref=float(model.qpos0[model.jnt_qposadr[j]]))
        bodies.append(entry)
    used = sorted(e["joint"] for e in bodies if e["joint"] >= 0)
    if used != list(range(7)):
        raise ValueError(f"the arm chain's joints are qpos {used}; expected the seven arm joints 0..6")
    return {"start": (start_pos, start_rot), "bodies": bodies, "tip": model.site_pos[tip.id].copy()}


def _lit(a) -> str:
    """A numpy array as a Python literal with every digit of the float64 value."""
    a = np.asarray(a, np.float64)
    if a.ndim == 0:
        return repr(float(a))
    return "[" + ", ".join(_lit(x) for x in a) + "]"


def _scale_text(scale: float, pi: str = "pi") -> str:
    """A joint step per unit action as text: "pi/16" for π/16, else its value."""
    return f"{pi}/16" if scale == math.pi / 16 else repr(scale)


def module_source(chain: dict, options, joint_low, joint_high, fixed_goal) -> str:
    """The numpy-only module for the env of ``options`` (an ``EnvOptions``)."""
    from envs.baxter_reach import CONTROLLED_JOINTS, SUCCESS_RADIUS

    start_pos, start_rot = chain["start"]
    bodies = ",\n".join(
        f"    # {e['name']}\n    ({_lit(e['pos'])},\n     {_lit(e['rot'])},\n"
        f"     {e['joint']}, {_lit(e['axis'])}, {_lit(e['anchor'])}, {_lit(e['ref'])})"
        for e in chain["bodies"]
    )
    return f'''"""Baxter right-arm reaching policy: numpy only (no mujoco, jax or apfjax needed).

  act(obs)                 -> action (3,) in [-1, 1], the trained actor, greedy
  tip_position(q7)         -> tip xyz (3,) in the origin frame, m
  observation(q7, goal)    -> obs for the actor, from a 7-joint reading
  joint_targets(q7, action)-> the next 7 joint targets, rad

Joints q7 are S0, S1, E0, E1, W0, W1, W2 in rad. The origin frame is the right S0
joint frame at q = 0. Weights load from {WEIGHTS} next to this file (or ``load(path)``).
Generated from the MJCF of the training scene: its arm chain's body poses and joint axes.
"""

import os

import numpy as np

OBSERVATION = {options.observation!r}  # "paper": tip, j1, j2, j4; "authors_code": tip, goal, j1, j2, j4
GOAL_MODE = {options.goal!r}
FIXED_GOAL = np.array({_lit(fixed_goal)})  # origin frame, m
SUCCESS_RADIUS = {SUCCESS_RADIUS!r}  # m
CONTROLLED = {tuple(CONTROLLED_JOINTS)!r}  # S0, S1, E1
ACTION_SCALE = {options.action_scale!r}  # rad per unit action ({_scale_text(options.action_scale)})
JOINT_LOW = np.array({_lit(joint_low)})
JOINT_HIGH = np.array({_lit(joint_high)})

# Forward kinematics: the parent of the first body in the origin frame, then per body
# (pos in parent, rotation in parent, q7 index of its hinge or -1, hinge axis, hinge
# anchor in the body, joint reference angle), then the tip site in the last body.
_START_POS = np.array({_lit(start_pos)})
_START_ROT = np.array({_lit(start_rot)})
_BODIES = [
{bodies},
]
_TIP = np.array({_lit(chain["tip"])})


def _axis_rotation(axis, angle):
    """Rotation matrices (..., 3, 3) about a unit ``axis`` (3,) by ``angle`` (...,) rad."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def tip_position(q7):
    """Tip position (..., 3) in the origin frame, m, for joint angles q7 (..., 7) rad."""
    q7 = np.asarray(q7, np.float64)
    batch = q7.shape[:-1]
    pos = np.broadcast_to(_START_POS, batch + (3,))
    rot = np.broadcast_to(_START_ROT, batch + (3, 3))
    for body_pos, body_rot, joint, axis, anchor, ref in _BODIES:
        pos = pos + rot @ np.asarray(body_pos)
        rot = rot @ np.asarray(body_rot)
        if joint >= 0:
            anchor = np.asarray(anchor)
            world_anchor = pos + rot @ anchor
            rot = rot @ _axis_rotation(np.asarray(axis), q7[..., joint] - ref)
            pos = world_anchor - rot @ anchor
    return pos + rot @ _TIP


def observation(q7, goal=None):
    """The actor's input (6,) or (9,) float32 for a joint reading q7 (7,) rad and the
    goal (3,) in the origin frame (needed for OBSERVATION = "authors_code")."""
    q7 = np.asarray(q7, np.float64)
    parts = [tip_position(q7)]
    if OBSERVATION == "authors_code":
        parts.append(FIXED_GOAL if goal is None else np.asarray(goal, np.float64))
    parts.append(q7[list(CONTROLLED)])
    return np.concatenate(parts).astype(np.float32)


def joint_targets(q7, action):
    """Next joint targets (7,) rad: q + clip(action, -1, 1) * ACTION_SCALE on S0, S1, E1,
    clipped to the joint limits; the other joints keep their reading."""
    q = np.array(q7, np.float64)
    idx = list(CONTROLLED)
    q[idx] = np.clip(q[idx] + np.clip(np.asarray(action, np.float64), -1.0, 1.0) * ACTION_SCALE,
                     JOINT_LOW[idx], JOINT_HIGH[idx])
    return q


_LAYERS = None


def load(path=None):
    """Load the actor's layers [(kernel (in, out), bias (out,)), ...] from an npz."""
    global _LAYERS
    path = path or os.path.join(os.path.dirname(os.path.abspath(__file__)), {WEIGHTS!r})
    with np.load(path) as npz:
        n = len([k for k in npz.files if k.startswith("w")])
        _LAYERS = [(npz[f"w{{i}}"].astype(np.float64), npz[f"b{{i}}"].astype(np.float64)) for i in range(n)]
    return _LAYERS


def act(obs):
    """Greedy action (..., 3) in [-1, 1] for obs (..., 6 or 9): ReLU MLP, tanh output."""
    layers = _LAYERS or load()
    x = np.asarray(obs, np.float64)
    for i, (w, b) in enumerate(layers):
        x = x @ w + b
        if i < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return np.tanh(x)
'''


def readme(meta: dict, agent: str, seed: int, run_dir: str) -> str:
    from envs.baxter_reach import load_model

    env = policy.env_options(meta)
    goal_line = ("goal = bp.FIXED_GOAL  # the scene's goal; this policy was trained on it"
                 if env.goal == "fixed" else "goal = np.array([0.4, -0.6, 0.6])  # your goal, origin frame, m")
    scale, scale_code = _scale_text(env.action_scale, "π"), _scale_text(env.action_scale)
    if env.step_mode == "kinematic":
        motion = "the arm reached each target before the next step (step mode `kinematic` sets the joints exactly)"
    else:
        check = env.collision_check
        where = {"every_substep": "every substep's pose", "final_pose": "the final pose only"}[check]
        seconds = env.substeps * float(load_model(env.collision, "kinematic").opt.timestep)
        motion = (f"position servos moved the joints toward each target for {seconds:g} s of simulated time, at up "
                  f"to {env.joint_speed_limit:g} rad/s (step mode `dynamic`), and collisions were checked on {where} "
                  f"(collision check `{check}`)")
    return textwrap.dedent(f"""\
    # Exported policy: {agent}, seed {seed}

    From `{os.path.basename(os.path.abspath(run_dir))}` after {meta['episodes_done']} episodes
    (observation `{env.observation}`, goal `{env.goal}`, step mode `{env.step_mode}`).
    Files: `{WEIGHTS}` (layer i: kernel `w{{i}}` (in, out), bias `b{{i}}`; ReLU, tanh output) and
    `{MODULE}` (numpy only).

    One control step: read the seven right-arm joints, build the observation, act,
    send the new joint targets (Δq = a·{scale} on S0, S1 and E1, clipped to the limits).

    ```python
    import numpy as np
    import baxter_policy as bp

    {goal_line}
    q7 = np.array(read_joint_angles())        # S0, S1, E0, E1, W0, W1, W2, rad
    obs = bp.observation(q7, goal)            # tip xyz (origin frame), [goal,] q[S0], q[S1], q[E1]
    action = bp.act(obs)                      # (3,) in [-1, 1]
    targets = bp.joint_targets(q7, action)    # q + clip(a, -1, 1) * {scale_code} on S0, S1, E1, within limits
    send_joint_positions(targets)             # then wait until the arm settles and repeat
    done = np.linalg.norm(bp.tip_position(targets) - goal) < bp.SUCCESS_RADIUS
    ```

    `read_joint_angles` and `send_joint_positions` stand for your robot's interface
    (e.g. the Baxter SDK's `limb.joint_angles()` and `limb.move_to_joint_positions()`).
    In training {motion}.
    """)


def export(run_dir: str, out_dir: str, agent: str | None = None, seed: int | None = None, load=None) -> dict:
    """Write actor.npz, baxter_policy.py and README.md for one run (``agent``, seed id
    ``seed``; defaults as ``actors.load``) into ``out_dir``. ``load(run_dir, agent, seed)``:
    where the actor comes from (default: the run's final actors, ``actors.load``).
    Returns {"weights", "module", "readme"} paths."""
    from envs.baxter_reach import FIXED_GOAL, load_model

    actor = (load or policy.load)(run_dir, agent, seed)
    meta, options = actor.meta, policy.env_options(actor.meta)
    model = load_model(options.collision, "kinematic")
    os.makedirs(out_dir, exist_ok=True)
    arrays = {}
    for i, (w, b) in enumerate(plain_layers_sized(actor.params, meta["obs_size"])):
        arrays[f"w{i}"], arrays[f"b{i}"] = w, b
    weights = os.path.join(out_dir, WEIGHTS)
    with atomic_path(weights) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
    module = os.path.join(out_dir, MODULE)
    write_text(module, module_source(arm_chain(model), options, model.jnt_range[:, 0], model.jnt_range[:, 1],
                                     FIXED_GOAL))
    note = os.path.join(out_dir, "README.md")
    write_text(note, readme(meta, actor.agent, actor.seed, run_dir))
    write_json(os.path.join(out_dir, "policy.json"), {"agent": actor.agent, "seed": actor.seed, **meta})
    return {"weights": weights, "module": module, "readme": note}
