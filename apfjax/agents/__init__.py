"""Off-policy agents behind one small interface (``Agent``), found by name.

An agent is one module here that exports ``CONFIG`` (the dataclass of its own config
section, named like the algorithm) and ``make(cfg, obs_size, action_size) -> Agent``;
``REGISTRY`` maps ``agent.algorithm`` to it. The config, the per-run hyperparameters
and the training loop learn everything else from those two names.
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
