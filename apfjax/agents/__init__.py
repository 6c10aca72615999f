"""Off-policy agents behind one small interface (see ``Agent``).

An agent is three pure functions over its own state pytree; the training loop and
the APF wrapper use nothing else, so TD3 or SAC plug in by adding a module here.
"""

from __future__ import annotations

from typing import Callable, NamedTuple


class Agent(NamedTuple):
    """init(rng, hp) -> state
    act(state, obs (O,), rng, hp, explore: bool) -> action (A,) in [-1, 1]
    update(state, batch: replay.Transition with a (B,) axis, hp, mask) -> (state, info dict);
        mask false must return the state unchanged, exactly (steps not taken)
    """

    init: Callable
    act: Callable
    update: Callable


def make(cfg, obs_size: int, action_size: int) -> Agent:
    """The agent named by ``cfg.agent.algorithm``."""
    if cfg.agent.algorithm == "ddpg":
        from apfjax.agents import ddpg

        return ddpg.make(cfg.agent, obs_size, action_size)
    raise ValueError(f"agent.algorithm={cfg.agent.algorithm!r}; allowed values: ['ddpg']")
