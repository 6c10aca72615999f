"""Off-policy agents behind one small interface (``Agent``), found by name.

An agent is one module (here, or anywhere importable) that exports ``CONFIG`` (the
dataclass of its own config section, which the config names like its registry key)
and ``make(cfg, obs_size, action_size) -> Agent``; ``REGISTRY`` maps
``agent.algorithm`` to it. The config, the per-run hyperparameters, the training
loop, the actors file, render and export learn everything else from those two names
and the ``Agent`` they return (``base.py``: its functions, greedy actor and info keys).
"""

from __future__ import annotations

from importlib import import_module

from apfjax.agents.base import Agent

# agent.algorithm -> its module: adding an agent is one file and one line here
REGISTRY = {
    "ddpg": import_module("apfjax.agents.ddpg"),
    "td3": import_module("apfjax.agents.td3"),
    "sac": import_module("apfjax.agents.sac"),
}

__all__ = ["Agent", "REGISTRY", "make"]


def make(cfg, obs_size: int, action_size: int) -> Agent:
    """The agent named by ``cfg.agent.algorithm`` (``cfg``: a Config)."""
    if cfg.agent.algorithm not in REGISTRY:
        raise ValueError(f"agent.algorithm={cfg.agent.algorithm!r}; allowed values: {list(REGISTRY)}")
    return REGISTRY[cfg.agent.algorithm].make(cfg, obs_size, action_size)
