"""Off-policy agents behind one small interface (``Agent``), found by name.

An agent is one module here that exports ``CONFIG`` (the dataclass of its own config
section, named like the algorithm) and ``make(cfg, obs_size, action_size) -> Agent``;
``REGISTRY`` maps ``agent.algorithm`` to it. The config, the per-run hyperparameters
and the training loop learn everything else from those two names.
"""

from __future__ import annotations

from apfjax.agents.base import Agent
from apfjax.agents import ddpg, sac, td3

REGISTRY = {
    "ddpg": ddpg,
    "td3": td3,
    "sac": sac,
}

__all__ = ["Agent", "REGISTRY", "make"]


def make(cfg, obs_size: int, action_size: int) -> Agent:
    """The agent named by ``cfg.agent.algorithm`` (``cfg``: a Config)."""
    if cfg.agent.algorithm not in REGISTRY:
        raise ValueError(f"agent.algorithm={cfg.agent.algorithm!r}; allowed values: {list(REGISTRY)}")
    return REGISTRY[cfg.agent.algorithm].make(cfg, obs_size, action_size)
