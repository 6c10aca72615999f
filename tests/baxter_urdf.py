"""The right arm of Rethink's Baxter URDF: joint origins, collision cylinders and a
numpy forward kinematics, independent of MuJoCo.

Source of every number: RethinkRobotics/baxter_common,
``baxter_description/urdf/baxter.urdf`` (the joints ``right_torso_arm_mount`` to
``right_hand``, the fixed joints ``right_e0_fixed`` and ``right_w0_fixed``, and each
link's ``<collision>`` cylinder). Frames follow the URDF: a joint's origin is
``xyz`` and ``rpy`` (fixed-axis roll, pitch, yaw: R = Rz(yaw) Ry(pitch) Rx(roll)) in its
parent link, and a revolute joint turns its child about the child's z axis.
"""

from __future__ import annotations

import numpy as np

HALF_PI = 1.57079632679

# (child link, parent link, origin xyz (m), origin rpy (rad), index of the revolute
# joint in (s0, s1, e0, e1, w0, w1, w2), or None for a fixed joint)
JOINTS = (
    ("right_arm_mount", "torso", (0.024645, -0.219645, 0.118588), (0.0, 0.0, -0.7854), None),
    ("right_upper_shoulder", "right_arm_mount", (0.055695, 0.0, 0.011038), (0.0, 0.0, 0.0), 0),
    ("right_lower_shoulder", "right_upper_shoulder", (0.069, 0.0, 0.27035), (-HALF_PI, 0.0, 0.0), 1),
    ("right_upper_elbow", "right_lower_shoulder", (0.102, 0.0, 0.0), (HALF_PI, 0.0, HALF_PI), 2),
    ("right_upper_elbow_visual", "right_lower_shoulder", (0.107, 0.0, 0.0), (HALF_PI, 0.0, HALF_PI), None),
    ("right_lower_elbow", "right_upper_elbow", (0.069, 0.0, 0.26242), (-HALF_PI, -HALF_PI, 0.0), 3),
    ("right_upper_forearm", "right_lower_elbow", (0.10359, 0.0, 0.0), (HALF_PI, 0.0, HALF_PI), 4),
    ("right_upper_forearm_visual", "right_lower_elbow", (0.088, 0.0, 0.0), (HALF_PI, 0.0, HALF_PI), None),
    ("right_lower_forearm", "right_upper_forearm", (0.01, 0.0, 0.2707), (-HALF_PI, -HALF_PI, 0.0), 5),
    ("right_wrist", "right_lower_forearm", (0.115975, 0.0, 0.0), (HALF_PI, 0.0, HALF_PI), 6),
    ("right_hand", "right_wrist", (0.0, 0.0, 0.11355), (0.0, 0.0, 0.0), None),
)

# link: (radius, length, z of the centre) of its collision cylinder, m. Every one lies
# along its link's z axis (origin rpy 0 0 0, x = y = 0).
CYLINDERS = {
    "right_upper_shoulder": (0.06, 0.2722, 0.1361),
    "right_lower_shoulder": (0.06, 0.12, 0.0),
    "right_upper_elbow": (0.06, 0.107, -0.0535),
    "right_upper_elbow_visual": (0.06, 0.273, 0.1365),
    "right_lower_elbow": (0.06, 0.10, 0.0),
    "right_upper_forearm": (0.06, 0.088, -0.044),
    "right_upper_forearm_visual": (0.06, 0.272, 0.136),
    "right_lower_forearm": (0.06, 0.10, 0.0),
    "right_wrist": (0.06, 0.165, 0.0),
    "right_hand": (0.04, 0.0464, -0.0232),
}


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation of a URDF origin's rpy."""
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def link_poses(q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Each link's rotation (n, 3, 3) and position (n, 3) in the torso frame (m) for
    joint vectors ``q`` (n, 7), rad."""
    n = len(q)
    poses = {"torso": (np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3)))}
    for child, parent, xyz, rpy, joint in JOINTS:
        rot_parent, pos_parent = poses[parent]
        rot = np.broadcast_to(rpy_matrix(*rpy), (n, 3, 3))
        if joint is not None:
            c, s = np.cos(q[:, joint]), np.sin(q[:, joint])
            turn = np.zeros((n, 3, 3))
            turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = c, -s, s, c, 1.0
            rot = rot @ turn
        poses[child] = (rot_parent @ rot, pos_parent + rot_parent @ np.asarray(xyz))
    return poses


def cylinder_axes(q: np.ndarray, links) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Centre (n, 3) and unit axis (n, 3) of each named link's collision cylinder, torso
    frame, for joint vectors ``q`` (n, 7)."""
    poses = link_poses(q)
    out = {}
    for link in links:
        rot, pos = poses[link]
        axis = rot[:, :, 2]
        out[link] = (pos + CYLINDERS[link][2] * axis, axis)
    return out
