"""Environments for apfjax: ``envs.make(options)`` or ``envs.make(name, **overrides)``.

Importing this package sets the XLA:CPU flag that MJX needs (see ``envs/_xla.py``),
so import it before running any JAX computation. The task modules load lazily, so
``import envs`` itself is cheap.
"""

import importlib

from envs._xla import ensure_cpu_flag

ensure_cpu_flag()

# name -> (module, class)
_REGISTRY = {"baxter_reach": ("envs.baxter_reach", "BaxterReach")}
_EXPORTS = {"BaxterReach": "envs.baxter_reach", "State": "envs.baxter_reach", "tip_position": "envs.baxter_reach"}


def make(spec="baxter_reach", **overrides):
    """Build a registered environment from ``spec``: its ``envs.options.EnvOptions``
    (whose ``name`` picks the env) or its name; ``overrides`` replace option fields."""
    from envs.options import EnvOptions

    options = spec if isinstance(spec, EnvOptions) else None
    name = options.name if options is not None else spec
    if name not in _REGISTRY:
        raise ValueError(f"unknown env {name!r}; allowed: {sorted(_REGISTRY)}")
    if options is None:
        options = EnvOptions(name=name)
    module, cls = _REGISTRY[name]
    return getattr(importlib.import_module(module), cls)(options, **overrides)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'envs' has no attribute {name!r}")


__all__ = ["BaxterReach", "State", "make", "tip_position"]
