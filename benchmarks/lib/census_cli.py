"""The command line and the JSON record shared by the census scripts in this folder
(``collision_census.py``, ``servo_census.py``): ``--episodes``, ``--seed`` and ``--json``."""

from __future__ import annotations

import argparse
import os
import platform
import sys

import mujoco
import numpy as np

from apfjax import io_utils


def parse_args(description: str, argv, default_episodes: int, episodes_help: str, json_help: str):
    """``argparse`` namespace with ``episodes`` (>= 1, else a one-line usage error, exit 2),
    ``seed`` (default 0) and ``json`` (a file name or None)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--episodes", type=int, default=default_episodes,
                        help=f"{episodes_help} (default {default_episodes})")
    parser.add_argument("--seed", type=int, default=0, help="seeds the resets and the actions (default 0)")
    parser.add_argument("--json", metavar="FILE", help=json_help)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes={args.episodes}; allowed: an integer >= 1")
    return args


def write_record(path: str, script: str, argv, env: dict, seed: int, figures: dict, seconds: float) -> None:
    """Writes the run's record to ``path`` as JSON (atomically): the command that made it
    (``script`` is the script's file), the env options, the seed, ``figures``, the wall
    time and the versions of MuJoCo, NumPy and Python."""
    command = f"python benchmarks/lib/{os.path.basename(script)} " + " ".join(argv or sys.argv[1:])
    io_utils.write_json(path, {"command": command, "env": dict(env), "seed": seed, **figures,
                               "seconds": round(seconds, 1), "mujoco": mujoco.__version__,
                               "numpy": np.__version__, "python": platform.python_version()})
