"""Where the shipped configs live: ``configs/`` of a checkout, or the copy that the
wheel carries inside the package (``apfjax/configs``, see setup.py).

``find_config`` lets ``--config configs/smoke.yaml`` (or ``smoke.yaml``, ``smoke``)
work from any directory and in an installed package: a path that exists is taken
as it is, else it is looked up among the shipped configs. A config's ``extends:``
resolves the same way, its path taken relative to the file (``shipped``).
"""

from __future__ import annotations

import os

_PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # apfjax/
_CHECKOUT = os.path.join(os.path.dirname(_PACKAGE), "configs")
_INSTALLED = os.path.join(_PACKAGE, "configs")
DEFAULT = "paper.yaml"


def config_dir() -> str:
    """The shipped configs' directory: the checkout's ``configs/`` where this package
    runs from a checkout, else the copy installed inside the package."""
    for candidate in (_CHECKOUT, _INSTALLED):
        if os.path.isfile(os.path.join(candidate, DEFAULT)):
            return candidate
    raise FileNotFoundError(f"no shipped configs: neither {_CHECKOUT} nor {_INSTALLED} holds {DEFAULT}")


def default_config() -> str:
    """Path of the paper preset (the default of ``train``)."""
    return os.path.join(config_dir(), DEFAULT)


def find_config(path: str) -> str:
    """``path`` if it exists; else the shipped config it names (``configs/x.yaml``,
    ``x.yaml`` or ``x``); else ``path`` unchanged (the loader then reports it)."""
    if os.path.exists(path):
        return path
    return shipped(path) or path


def shipped(name: str) -> str | None:
    """The shipped config that ``name`` names (``configs/x.yaml``, ``x.yaml`` or ``x``),
    or None."""
    rel = name[len("configs/"):] if name.startswith("configs/") else name
    if not rel.endswith((".yaml", ".yml")):
        rel += ".yaml"
    try:
        found = os.path.join(config_dir(), rel)
    except FileNotFoundError:
        return None
    return found if os.path.isfile(found) else None

