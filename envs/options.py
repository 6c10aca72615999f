"""The Baxter reach env's options: one frozen dataclass with its defaults and checks.

``EnvOptions`` is what the env constructors (``envs/baxter_reach.py``, ``envs/gym.py``)
take and what the config's ``env:`` section is. Each field carries its checks
(allowed values, bounds, a doc line) in its metadata, made by ``setting``; the
config reads the same metadata for its other sections, so one field helper and one
set of checks serve both. ``problem(options)`` gives the first thing wrong (a field,
or a rule between fields), as one line.

Plain data: importing this module loads neither JAX nor MuJoCo. Each mapping of
allowed values is ordered; its first key is the default.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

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
OBSERVATIONS_WITH_GOAL = ("authors_code",)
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


# -------------------------------------------------------------------- fields and their checks
def setting(default, *, vmap: bool = False, choices=None, low=None, high=None, low_open: bool = False,
            words: tuple = (), doc: str = ""):
    """A dataclass field with its checks: ``choices`` (allowed values), ``low``/``high``
    (inclusive bounds; ``low_open`` makes the lower one strict), ``words`` (strings
    allowed besides a number, e.g. ("auto",), for a field typed ``int | str``), ``doc``
    (a short note), ``vmap`` (a number that may differ between the runs of one jitted
    call; see ``apfjax/fields.py``)."""
    meta = {"vmap": vmap, "choices": choices, "low": low, "high": high, "low_open": low_open, "words": words,
            "doc": doc}
    return field(default=default, metadata=meta)


def type_name(f) -> str:
    """A dataclass field's type as a name ("float", "int", "int | str", ...), whether
    the module declaring it uses string annotations or not."""
    return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))


def number_type(f) -> str:
    """The numeric part of a field's type: "int" for ``int | str`` (a number or one of
    its ``words``), else ``type_name``."""
    return type_name(f).split("|")[0].strip()


def bounds_text(meta) -> str:
    """A field's bounds as text, e.g. ">= 1" or "> 0 and <= 1"."""
    parts = []
    if meta.get("low") is not None:
        parts.append(f"{'>' if meta.get('low_open') else '>='} {meta['low']}")
    if meta.get("high") is not None:
        parts.append(f"<= {meta['high']}")
    return " and ".join(parts)


_TYPES = {"str": str, "int": int, "float": (int, float), "bool": bool, "tuple": tuple}


def field_problem(key: str, value, f) -> str | None:
    """What is wrong with ``value`` for the field ``f`` (shown as ``key``), in one line
    naming what is allowed; None if nothing. Checks the type, ``words``, ``choices``,
    the bounds and finiteness (a tuple's items are the caller's to check)."""
    meta, kind = f.metadata, number_type(f)
    words = meta.get("words") or ()
    if words and isinstance(value, str):
        if value not in words:
            return f"{key}={value!r} is not allowed; allowed: a number {bounds_text(meta)} or " + \
                " or ".join(repr(w) for w in words)
        return None
    if kind in ("int", "float") and isinstance(value, bool):
        return f"{key}={value!r} must be a number, not a bool"
    if not isinstance(value, _TYPES[kind]):
        return f"{key}={value!r} must be of type {kind}"
    if meta.get("choices") and value not in meta["choices"]:
        return f"{key}={value!r} is not allowed; allowed values: {list(meta['choices'])}"
    low, high = meta.get("low"), meta.get("high")
    if low is not None and (value < low or (meta.get("low_open") and value == low)):
        op = ">" if meta.get("low_open") else ">="
        return f"{key}={value!r} is out of range; allowed: {op} {low}" + (f" and <= {high}" if high is not None else "")
    if high is not None and value > high:
        return f"{key}={value!r} is out of range; allowed: <= {high}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"{key}={value!r} must be finite"
    return None


# -------------------------------------------------------------------- the options
@dataclass(frozen=True)
class EnvOptions:
    """Everything that fixes the task. Defaults: the paper's text (π/16 rad per unit
    action among them); ``substeps`` and ``joint_speed_limit`` are the authors' scene's
    (7 × 0.05 s per RL step, 1.5 rad/s)."""

    name: str = setting("baxter_reach", choices=("baxter_reach",), doc="registered environment")
    step_mode: str = setting("kinematic", choices=allowed("step_mode"), doc=describe("step_mode"))
    goal: str = setting("fixed", choices=allowed("goal"), doc=describe("goal"))
    observation: str = setting("paper", choices=allowed("observation"), doc=describe("observation"))
    collision: str = setting("authors", choices=allowed("collision"), doc=describe("collision"))
    max_steps: int = setting(100, low=1, doc="time limit in steps; a collision gives -max_steps")
    time_limit_quirk: bool = setting(False, doc="authors: max_steps+1 steps, -1 on the last")
    collision_check: str = setting("every_substep", choices=allowed("collision_check"),
                                   doc=describe("collision_check"))
    action_scale: float = setting(math.pi / 16, low=0.0, low_open=True,
                                  doc="joint target change per unit action, rad (pi/16 = 0.196)")
    substeps: int = setting(7, low=1, doc="dynamic stepping: physics steps (the MJCF's 0.05 s timestep) per RL step")
    joint_speed_limit: float = setting(1.5, low=0.0, low_open=True,
                                       doc="dynamic stepping: the servo setpoints move at most this fast, rad/s")


def rule_problem(options: EnvOptions, prefix: str = "") -> str | None:
    """A rule between fields that ``options`` breaks, in one line (keys shown as
    ``prefix`` + field name, e.g. "env.goal"); None if it breaks none."""
    if options.goal == "box" and options.observation not in OBSERVATIONS_WITH_GOAL:
        return (f"{prefix}goal='box' needs the goal in the observation; {prefix}observation="
                f"{options.observation!r} lacks it. Allowed {prefix}observation for a random goal: "
                f"{list(OBSERVATIONS_WITH_GOAL)}")
    return None


def problem(options: EnvOptions, prefix: str = "") -> str | None:
    """The first thing wrong with ``options`` (a field's value, then the rules), in one
    line; None if nothing."""
    for f in dataclasses.fields(options):
        found = field_problem(prefix + f.name, getattr(options, f.name), f)
        if found:
            return found
    return rule_problem(options, prefix)


def resolve(options: EnvOptions | None = None, **overrides) -> EnvOptions:
    """``options`` (default: ``EnvOptions()``) with ``overrides`` replaced, checked:
    a bad value or an unknown name raises ``ValueError`` in one line."""
    options = EnvOptions() if options is None else options
    names = [f.name for f in dataclasses.fields(EnvOptions)]
    unknown = [k for k in overrides if k not in names]
    if unknown:
        raise ValueError(f"unknown env option {unknown[0]!r}; allowed: {names}")
    options = dataclasses.replace(options, **overrides)
    found = problem(options)
    if found:
        raise ValueError(found)
    return options
