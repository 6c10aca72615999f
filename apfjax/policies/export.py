"""Export one run's greedy policy for a robot: plain weights, a numpy-only module, a README.

``export(run_dir, out_dir, agent, seed)`` (``seed``: a seed id) writes into ``out_dir``:

  actor.npz         kernel ``w{i}`` (in, out) and bias ``b{i}`` (out,) of layer i,
                    float32; ReLU between layers, tanh after the last
  baxter_policy.py  numpy only: ``act(obs)``, ``tip_position(q7)``, ``observation``,
                    ``joint_targets``, ``collides(q7)``, ``clearance(q7)`` and
                    ``START_JOINTS``; the forward kinematics are the MJCF's arm chain
                    (body poses, joint axes, the tip site) written out as numbers, the
                    collision check its arm capsules, the obstacles they may touch
                    (fixed, in the origin frame) and MuJoCo's contact filter between them
  README.md         how a 7-joint reading becomes an observation and an action
                    becomes joint targets, refused where they collide
  policy.json       agent, seed, the actors file's meta and ``START_JOINTS``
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


# MuJoCo geom types the exported collision check computes (mjtGeom values)
_KINDS = {0: "plane", 2: "sphere", 3: "capsule"}


def _may_touch(model, g1: int, g2: int) -> bool:
    """Whether MuJoCo's contact filter lets geoms ``g1`` and ``g2`` touch: not on one
    welded body, nor on a welded body and its welded parent (unless that is the world),
    compatible contype / conaffinity bits, and their bodies not an excluded pair."""
    import mujoco

    b1, b2 = int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2])
    w1, w2 = int(model.body_weldid[b1]), int(model.body_weldid[b2])
    if w1 == w2:
        return False
    p1, p2 = int(model.body_weldid[model.body_parentid[w1]]), int(model.body_weldid[model.body_parentid[w2]])
    filter_parent = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT
    if filter_parent and w1 and w2 and (w1 == p2 or w2 == p1):
        return False
    if not (model.geom_contype[g1] & model.geom_conaffinity[g2] or model.geom_contype[g2] & model.geom_conaffinity[g1]):
        return False
    return ((min(b1, b2) << 16) + max(b1, b2)) not in set(model.exclude_signature.tolist())


def collision_model(model, chain: dict) -> dict:
    """The scene's collision verdict as numbers, for the arm chain ``chain`` (``arm_chain``).

    Returns {"arm": [{name, body (index into chain["bodies"]), a, b (3,) segment ends in
    that body, radius}], "obstacles": [{name, kind ("capsule": a, b the segment ends;
    "sphere": a the centre; "plane": a a point, b the unit normal), radius}] fixed in the
    origin frame, "touch": (arm, obstacles) bool, the pairs MuJoCo's contact filter lets
    touch}. Lengths in m. Only geoms that may touch an arm geom are obstacles; they must
    be capsules, spheres or planes on bodies that no joint moves."""
    import mujoco

    chain_index = {model.body(e["name"]).id: i for i, e in enumerate(chain["bodies"])}
    arm = [g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in chain_index
           and (model.geom_contype[g] or model.geom_conaffinity[g])]
    others = [g for g in range(model.ngeom) if g not in arm]
    for g1 in arm:
        for g2 in arm:
            if g1 < g2 and _may_touch(model, g1, g2):
                raise ValueError(f"geoms {model.geom(g1).name!r} and {model.geom(g2).name!r} of the arm may touch "
                                 "each other; the exported collision check has no self-collision")
    obstacles = [g for g in others if any(_may_touch(model, a, g) for a in arm)]
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    site = model.site("origin").id
    origin_pos, origin_rot = data.site_xpos[site], data.site_xmat[site].reshape(3, 3)

    def axis_ends(pos, rot, half):
        return pos - rot[:, 2] * half, pos + rot[:, 2] * half

    arm_out = []
    for g in arm:
        if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
            raise ValueError(f"arm geom {model.geom(g).name!r}: the exported collision check models capsules")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        a, b = axis_ends(model.geom_pos[g], rot.reshape(3, 3), model.geom_size[g, 1])
        arm_out.append({"name": model.geom(g).name, "body": chain_index[int(model.geom_bodyid[g])], "a": a, "b": b,
                        "radius": float(model.geom_size[g, 0])})
    obstacle_out = []
    for g in obstacles:
        name, kind = model.geom(g).name, _KINDS.get(int(model.geom_type[g]))
        if kind is None:
            raise ValueError(f"obstacle geom {name!r}: the exported collision check models {sorted(_KINDS.values())}")
        if model.body_weldid[model.geom_bodyid[g]] != 0:
            raise ValueError(f"obstacle geom {name!r} moves with a joint; the exported collision check needs fixed "
                             "obstacles")
        pos = (data.geom_xpos[g] - origin_pos) @ origin_rot
        rot = origin_rot.T @ data.geom_xmat[g].reshape(3, 3)
        if kind == "capsule":
            a, b = axis_ends(pos, rot, model.geom_size[g, 1])
        else:
            a, b = pos, (rot[:, 2] if kind == "plane" else np.zeros(3))
        obstacle_out.append({"name": name, "kind": kind, "a": a, "b": b,
                             "radius": 0.0 if kind == "plane" else float(model.geom_size[g, 0])})
    touch = np.array([[_may_touch(model, a, g) for g in obstacles] for a in arm], bool)
    return {"arm": arm_out, "obstacles": obstacle_out, "touch": touch}


def _lit(a) -> str:
    """A numpy array as a Python literal with every digit of the float64 value."""
    a = np.asarray(a, np.float64)
    if a.ndim == 0:
        return repr(float(a))
    return "[" + ", ".join(_lit(x) for x in a) + "]"


def _scale_text(scale: float, pi: str = "pi") -> str:
    """A joint step per unit action as text: "pi/16" for π/16, else its value."""
    return f"{pi}/16" if scale == math.pi / 16 else repr(scale)


def _touch_rows(touch: np.ndarray) -> str:
    """TOUCH's rows as strings of 0/1, one per arm capsule."""
    return "".join(f'    "{"".join("1" if t else "0" for t in row)}",\n' for row in touch)


def module_source(model, options, fixed_goal) -> str:
    """The numpy-only module for the env of ``options`` (an ``EnvOptions``) on ``model``,
    the scene as ``envs.baxter_reach.load_model(options.collision)`` builds it."""
    from envs.baxter_reach import CONTROLLED_JOINTS, SUCCESS_RADIUS

    chain = arm_chain(model)
    collision = collision_model(model, chain)
    start_pos, start_rot = chain["start"]
    bodies = ",\n".join(
        f"    # {e['name']}\n    ({_lit(e['pos'])},\n     {_lit(e['rot'])},\n"
        f"     {e['joint']}, {_lit(e['axis'])}, {_lit(e['anchor'])}, {_lit(e['ref'])})"
        for e in chain["bodies"]
    )
    arm = "".join(f"    ({c['name']!r}, {c['body']}, {_lit(c['a'])}, {_lit(c['b'])}, {c['radius']!r}),\n"
                  for c in collision["arm"])
    obstacles = "".join(f"    ({o['name']!r}, {o['kind']!r}, {_lit(o['a'])}, {_lit(o['b'])}, {o['radius']!r}),\n"
                        for o in collision["obstacles"])
    kinds = ", ".join(f"{sum(o['kind'] == k for o in collision['obstacles'])} {k}s"
                      for k in ("capsule", "sphere", "plane") if any(o["kind"] == k for o in collision["obstacles"]))
    header = f'''"""Baxter right-arm reaching policy: numpy only (no mujoco, jax or apfjax needed).

  act(obs)                  -> action (3,) in [-1, 1], the trained actor, greedy
  tip_position(q7)          -> tip xyz (3,) in the origin frame, m
  observation(q7, goal)     -> obs for the actor, from a 7-joint reading
  joint_targets(q7, action) -> the next 7 joint targets, rad
  collides(q7)              -> whether the arm touches an obstacle of the training scene
  clearance(q7)             -> the arm's least gap to those obstacles, m (< 0: they overlap)

Joints q7 are S0, S1, E0, E1, W0, W1, W2 in rad; START_JOINTS is the pose every training
episode starts from. The origin frame is the right S0 joint frame at q = 0. The weights
are read from {WEIGHTS} next to this file (or ``load(path)``). Generated from the MJCF of
the training scene: its arm chain's body poses and joint axes, and its collision shapes.
"""

import os

import numpy as np

WEIGHTS = {WEIGHTS!r}
OBSERVATION = {options.observation!r}  # "paper": tip, j1, j2, j4; "authors_code": tip, goal, j1, j2, j4
GOAL_MODE = {options.goal!r}
FIXED_GOAL = np.array({_lit(fixed_goal)})  # origin frame, m
SUCCESS_RADIUS = {SUCCESS_RADIUS!r}  # m
CONTROLLED = {tuple(CONTROLLED_JOINTS)!r}  # S0, S1, E1
ACTION_SCALE = {options.action_scale!r}  # rad per unit action ({_scale_text(options.action_scale)})
JOINT_LOW = np.array({_lit(model.jnt_range[:, 0])})
JOINT_HIGH = np.array({_lit(model.jnt_range[:, 1])})
START_JOINTS = np.array({_lit(model.qpos0[:7])})  # every episode starts here, rad

# Forward kinematics: the parent of the first body in the origin frame, then per body
# (pos in parent, rotation in parent, q7 index of its hinge or -1, hinge axis, hinge
# anchor in the body, joint reference angle), then the tip site in the last body.
_START_POS = np.array({_lit(start_pos)})
_START_ROT = np.array({_lit(start_rot)})
_BODIES = [
{bodies},
]
_TIP = np.array({_lit(chain["tip"])})

# Collision model (env.collision {options.collision!r}): the arm's capsules and
# {len(collision["obstacles"])} fixed obstacles ({kinds}). A pose collides where a pair that TOUCH
# allows overlaps: the gap between the two shapes is below 0 m, as MuJoCo's contact
# distance is when the training env ends an episode with the collision penalty.
# ARM_CAPSULES: (name, index into _BODIES, segment end a, end b (3,) in that body, radius m)
ARM_CAPSULES = [
{arm}]
# OBSTACLES, origin frame: (name, kind, a, b, radius m); a capsule's segment is a-b, a
# sphere's centre a, a plane passes through a with unit normal b (radius 0)
OBSTACLES = [
{obstacles}]
# TOUCH[i, j]: ARM_CAPSULES[i] may touch OBSTACLES[j] (MuJoCo's contact filter: the
# contype/conaffinity bits and the scene's excluded body pairs)
TOUCH = np.array([[c == "1" for c in row] for row in (
{_touch_rows(collision["touch"])})], bool).reshape(len(ARM_CAPSULES), len(OBSTACLES))
'''
    return header + _MODULE_FUNCTIONS


# The generated module's functions: plain source (no generated numbers), appended to
# the constants ``module_source`` writes.
_MODULE_FUNCTIONS = '''

def _axis_rotation(axis, angle):
    """Rotation matrices (..., 3, 3) about a unit ``axis`` (3,) by ``angle`` (...,) rad."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def _body_frames(q7):
    """Per body of _BODIES its position (..., 3) and rotation (..., 3, 3) in the origin
    frame, for joint angles q7 (..., 7) rad."""
    q7 = np.asarray(q7, np.float64)
    batch = q7.shape[:-1]
    pos = np.broadcast_to(_START_POS, batch + (3,))
    rot = np.broadcast_to(_START_ROT, batch + (3, 3))
    frames = []
    for body_pos, body_rot, joint, axis, anchor, ref in _BODIES:
        pos = pos + rot @ np.asarray(body_pos)
        rot = rot @ np.asarray(body_rot)
        if joint >= 0:
            anchor = np.asarray(anchor)
            world_anchor = pos + rot @ anchor
            rot = rot @ _axis_rotation(np.asarray(axis), q7[..., joint] - ref)
            pos = world_anchor - rot @ anchor
        frames.append((pos, rot))
    return frames


def tip_position(q7):
    """Tip position (..., 3) in the origin frame, m, for joint angles q7 (..., 7) rad."""
    pos, rot = _body_frames(q7)[-1]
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


def _vectors(rows, column):
    return np.array([row[column] for row in rows], np.float64).reshape(len(rows), 3)


_ARM_BODY = np.array([c[1] for c in ARM_CAPSULES], int)
_ARM_A, _ARM_B = _vectors(ARM_CAPSULES, 2), _vectors(ARM_CAPSULES, 3)
_ARM_R = np.array([c[4] for c in ARM_CAPSULES], np.float64)
_OBSTACLE_A, _OBSTACLE_B = _vectors(OBSTACLES, 2), _vectors(OBSTACLES, 3)
_OBSTACLE_R = np.array([o[4] for o in OBSTACLES], np.float64)
_BY_KIND = {kind: np.array([j for j, o in enumerate(OBSTACLES) if o[1] == kind], int)
            for kind in ("capsule", "sphere", "plane")}


def _segment_gap(p1, q1, p2, q2):
    """Least distance (...) between segments p1-q1 and p2-q2 (..., 3), each of nonzero
    length: the closest points' parameters s, t in [0, 1] along each, found on the
    infinite lines and then clamped, s again for a clamped t (parallel segments: s = 0)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = (d1 * d1).sum(-1), (d2 * d2).sum(-1)
    b, c, f = (d1 * d2).sum(-1), (d1 * r).sum(-1), (d2 * r).sum(-1)
    denom = a * e - b * b
    parallel = denom <= 1e-12 * a * e
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denom), 0.0, 1.0))
    t = (b * s + f) / e
    s = np.where(t < 0.0, np.clip(-c / a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(p1 + d1 * s[..., None] - p2 - d2 * t[..., None], axis=-1)


def _point_segment_gap(p, a, b):
    """Distance (...) from points p to segments a-b (..., 3) of nonzero length."""
    d = b - a
    t = np.clip(((p - a) * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    return np.linalg.norm(a + d * t[..., None] - p, axis=-1)


def clearance(q7):
    """The least gap (...) in m, over the pairs TOUCH allows, between the arm's capsules
    and the obstacles for joint angles q7 (..., 7) rad; below 0 where they overlap."""
    frames = _body_frames(q7)
    pos = np.stack([p for p, _ in frames], -2)[..., _ARM_BODY, :]  # (..., capsules, 3)
    rot = np.stack([r for _, r in frames], -3)[..., _ARM_BODY, :, :]
    a = (pos + np.einsum("...kij,kj->...ki", rot, _ARM_A))[..., :, None, :]  # (..., capsules, 1, 3)
    b = (pos + np.einsum("...kij,kj->...ki", rot, _ARM_B))[..., :, None, :]
    core = np.empty(a.shape[:-2] + (len(OBSTACLES),))  # (..., capsules, obstacles)
    j = _BY_KIND["capsule"]
    core[..., j] = _segment_gap(a, b, _OBSTACLE_A[j], _OBSTACLE_B[j])
    j = _BY_KIND["sphere"]
    core[..., j] = _point_segment_gap(_OBSTACLE_A[j], a, b)
    j = _BY_KIND["plane"]
    point, normal = _OBSTACLE_A[j], _OBSTACLE_B[j]
    core[..., j] = np.minimum(((a - point) * normal).sum(-1), ((b - point) * normal).sum(-1))
    gap = core - _ARM_R[:, None] - _OBSTACLE_R
    return np.where(TOUCH, gap, np.inf).min(axis=(-2, -1), initial=np.inf)


def collides(q7):
    """Whether the arm at joint angles q7 (7,) rad touches an obstacle it may touch in
    the training scene: a bool (an array (...) for q7 (..., 7))."""
    hit = clearance(q7) < 0.0
    return bool(hit) if hit.ndim == 0 else hit


_LAYERS = None


def load(path=None):
    """Load the actor's layers [(kernel (in, out), bias (out,)), ...] from an npz."""
    global _LAYERS
    path = path or os.path.join(os.path.dirname(os.path.abspath(__file__)), WEIGHTS)
    with np.load(path) as npz:
        n = len([k for k in npz.files if k.startswith("w")])
        _LAYERS = [(npz[f"w{i}"].astype(np.float64), npz[f"b{i}"].astype(np.float64)) for i in range(n)]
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
    obstacles = {"authors": "torso and pedestal", "full": "torso, pedestal, head, left arm and floor"}[env.collision]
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

    Training episodes start at `bp.START_JOINTS` (all seven joints at 0 rad). One control
    step: read the seven right-arm joints, build the observation, act, check the new joint
    targets (Δq = a·{scale} on S0, S1 and E1, clipped to the limits) against the training
    scene's collision model ({obstacles}), and send them.

    ```python
    import numpy as np
    import baxter_policy as bp

    {goal_line}
    q7 = np.array(read_joint_angles())        # S0, S1, E0, E1, W0, W1, W2, rad
    obs = bp.observation(q7, goal)            # tip xyz (origin frame), [goal,] q[S0], q[S1], q[E1]
    action = bp.act(obs)                      # (3,) in [-1, 1]
    targets = bp.joint_targets(q7, action)    # q + clip(a, -1, 1) * {scale_code} on S0, S1, E1, within limits
    if bp.collides(targets):                  # the next pose would touch an obstacle: stop, send nothing
        raise RuntimeError(f"refused: joint targets {{np.round(targets, 3).tolist()}} collide")
    send_joint_positions(targets)             # then wait until the arm settles and repeat
    done = np.linalg.norm(bp.tip_position(targets) - goal) < bp.SUCCESS_RADIUS
    ```

    `read_joint_angles` and `send_joint_positions` stand for your robot's interface
    (e.g. the Baxter SDK's `limb.joint_angles()` and `limb.move_to_joint_positions()`).
    In training {motion}.
    The guard checks the pose the step ends in; `bp.collides` takes a batch of poses, so
    `bp.collides(np.linspace(q7, targets, 8)).any()` checks the straight joint-space path
    there too. `bp.clearance(q7)` is the arm's least gap to the obstacles, in m. The model
    is the training scene's (apfjax's `docs/collision_model.md`: primitives fitted to
    Rethink's collision model of Baxter); it knows nothing of the robot's surroundings.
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
    write_text(module, module_source(model, options, FIXED_GOAL))
    note = os.path.join(out_dir, "README.md")
    write_text(note, readme(meta, actor.agent, actor.seed, run_dir))
    write_json(os.path.join(out_dir, "policy.json"),
               {"agent": actor.agent, "seed": actor.seed, **meta, "START_JOINTS": model.qpos0[:7].tolist()})
    return {"weights": weights, "module": module, "readme": note}
