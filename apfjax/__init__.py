"""apfjax: off-policy agents (DDPG, TD3, SAC) with and without APF reward shaping on
the Baxter reaching task, all runs in one jitted call.

Importing apfjax sets the XLA:CPU flag that MJX needs before JAX starts a backend.
"""

import envs  # noqa: F401  (sets XLA_FLAGS; cheap: the task modules load lazily)

__version__ = "0.1.0"
