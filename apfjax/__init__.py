"""apfjax: DDPG and APF-DDPG on the Baxter reaching task, all runs in one jitted call.

Importing apfjax sets the XLA:CPU flag that MJX needs before JAX starts a backend.
"""

import envs  # noqa: F401  (sets XLA_FLAGS; cheap: the task modules load lazily)

__version__ = "0.1.0"
