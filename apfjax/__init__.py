"""apfjax: off-policy agents (DDPG, TD3, SAC) with and without APF reward shaping on
the Baxter reaching task, all runs in one jitted call.

Importing apfjax applies the process settings before JAX starts a backend: the
XLA:CPU flag that MJX needs (``envs/_xla.py``), the GPU determinism flag and the
persistent compile cache (``apfjax/settings.py``). It does not import JAX.
"""

import envs  # noqa: F401  (sets the XLA:CPU flag; cheap: the task modules load lazily)
from apfjax import settings as _settings

_settings.apply_before_jax()

__version__ = "0.1.0"
