"""The allowed values of the Baxter reach env's options, each with what it means.

The env (``envs/baxter_reach.py``), the config (``apfjax/config.py``) and the config
reference all read these. Plain data: importing this module loads neither JAX nor
MuJoCo. Each mapping is ordered; its first key is the default.
"""

from __future__ import annotations

STEP_MODES = {
    "kinematic": "set the joints, then forward kinematics and collision",
    "dynamic": "position servos track the target through physics substeps",
}
GOALS = {
    "fixed": "the scene's default goal",
    "box": "a random goal per episode, drawn from the authors' box",
}
OBSERVATIONS = {
    "paper": "tip xyz, joints 1, 2, 4 (6 numbers)",
    "authors_code": "tip xyz, goal xyz, joints 1, 2, 4 (9 numbers)",
}
COLLISIONS = {
    "authors": "right arm against torso, pedestal and base",
    "full": "also head, left arm and floor",
}
COLLISION_CHECKS = {
    "every_substep": "dynamic stepping checks contacts on the pose of every physics substep and the final one",
    "final_pose": "dynamic stepping checks contacts only on the pose after the last substep (the authors' code); "
                  "kinematic stepping has one pose per step and checks it under either value",
}

# option name -> its allowed values, for code that checks or documents all of them
ENV_OPTIONS = {"step_mode": STEP_MODES, "goal": GOALS, "observation": OBSERVATIONS, "collision": COLLISIONS,
               "collision_check": COLLISION_CHECKS}


def allowed(option: str) -> tuple:
    """The allowed values of ``option`` (a key of ``ENV_OPTIONS``), default first."""
    return tuple(ENV_OPTIONS[option])


def describe(option: str) -> str:
    """One line for a reference: ``"kinematic" (set the joints, ...), "dynamic" (...)``."""
    return "; ".join(f'"{value}": {meaning}' for value, meaning in ENV_OPTIONS[option].items())
