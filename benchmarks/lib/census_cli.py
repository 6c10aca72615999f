"""The command line and the JSON record shared by the census scripts in this folder
(``collision_census.py``, ``servo_census.py``): ``--episodes``, ``--seed`` and ``--json``."""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys

import mujoco
import numpy as np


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


def write_record(path: str, script: str, argv, record: dict) -> None:
    """Writes ``record`` to ``path`` as JSON, led by the command that made it (``script``
    is the script's file) and followed by the versions of MuJoCo, NumPy and Python."""
    command = f"python benchmarks/lib/{os.path.basename(script)} " + " ".join(argv or sys.argv[1:])
    record = {"command": command, **record,
              "mujoco": mujoco.__version__, "numpy": np.__version__, "python": platform.python_version()}
    with open(path, "w") as f:
        json.dump(record, f, indent=2)
        f.write("\n")
