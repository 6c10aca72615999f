"""The arrays of a run's ``metrics.npz``: their names and dtypes (no jax, no numpy).

Every array is shaped (agents, seeds, episodes); the file also holds ``agents``,
the run names in config order. The trainer's per-episode metrics start with these
fields, the run directory writer saves them, and the analysis reads them.
"""

AGENTS = "agents"
# (agents, seeds, episodes) each, in this order.
NAMES = ("env_return", "shaped_return", "length", "success", "collision", "final_distance", "apf_updates")
# numpy dtype names as saved; unlisted arrays are float32.
DTYPES = {"length": "int32", "success": "bool", "collision": "bool", "apf_updates": "int32"}


def dtype(name: str) -> str:
    """The saved dtype name of array ``name`` (one of ``NAMES``)."""
    return DTYPES.get(name, "float32")


def check_fields(fields) -> None:
    """Raise ValueError unless ``fields`` (e.g. a NamedTuple's ``_fields``) starts with ``NAMES``."""
    if tuple(fields[: len(NAMES)]) != NAMES:
        raise ValueError(f"per-episode metrics must start with {NAMES}, got {tuple(fields)}")
