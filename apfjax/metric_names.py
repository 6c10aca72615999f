"""The arrays of a run's ``metrics.npz``: their names and dtypes (no jax, no numpy).

The per-episode arrays are shaped (agents, seeds, episodes); the file also holds
``agents``, the run names in config order. The trainer's per-episode metrics start
with these fields, the run directory writer saves them, and the analysis reads them.

A finished run also holds the greedy evaluation of its final policies (see
``rollout.evaluate_agents``), shaped (agents, seeds, goals): whether each greedy
episode ended at the goal, and the tip-goal distance after its last step (m).
"""

AGENTS = "agents"
# (agents, seeds, episodes) each, in this order.
NAMES = ("env_return", "shaped_return", "length", "success", "collision", "final_distance", "apf_updates")
# (agents, seeds, goals) each; present once a run has reached train.episodes.
GREEDY = ("greedy_success", "greedy_final_distance")
# numpy dtype names as saved; unlisted arrays are float32.
DTYPES = {"length": "int32", "success": "bool", "collision": "bool", "apf_updates": "int32",
          "greedy_success": "bool"}


def dtype(name: str) -> str:
    """The saved dtype name of array ``name`` (one of ``NAMES`` or ``GREEDY``)."""
    return DTYPES.get(name, "float32")


def check_fields(fields) -> None:
    """Raise ValueError unless ``fields`` (e.g. a NamedTuple's ``_fields``) starts with ``NAMES``."""
    if tuple(fields[: len(NAMES)]) != NAMES:
        raise ValueError(f"per-episode metrics must start with {NAMES}, got {tuple(fields)}")
