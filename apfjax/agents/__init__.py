"""Off-policy agents behind one small interface (``Agent``), found by name.

An agent is one module (here, or anywhere importable) that exports ``CONFIG`` (the
dataclass of its own config section, which the config names like its registry key)
and ``make(spec, obs_size, action_size) -> Agent`` (``spec``: an ``AgentSpec``);
``REGISTRY`` maps ``agent.algorithm`` to it. The config reads the registry whenever
it builds a config, so a module registered at any time before its config is loaded
is a choice. The config, the per-run hyperparameters, the training loop, the actors
file, render and export learn everything else from those two names and the
``Agent`` they return (``base.py``: its functions, greedy actor and info keys).
"""

from __future__ import annotations

from importlib import import_module

from apfjax.agents.base import Agent, AgentSpec

# agent.algorithm -> its module: adding an agent is one file and one line here
REGISTRY = {
    "ddpg": import_module("apfjax.agents.ddpg"),
    "td3": import_module("apfjax.agents.td3"),
    "sac": import_module("apfjax.agents.sac"),
}

__all__ = ["Agent", "AgentSpec", "REGISTRY", "make"]


def make(spec: AgentSpec, obs_size: int, action_size: int) -> Agent:
    """The agent named by ``spec.shared.algorithm``, built from ``spec``."""
    algorithm = spec.shared.algorithm
    if algorithm not in REGISTRY:
        raise ValueError(f"agent.algorithm={algorithm!r}; allowed values: {list(REGISTRY)}")
    return REGISTRY[algorithm].make(spec, obs_size, action_size)
