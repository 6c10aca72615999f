"""Seed ids: the number a user sees for a seed, everywhere (flags, CSV files, reports,
actors files, exports).

A run with ``train.seed = s`` and ``train.seeds = n`` holds seed ids s … s+n−1, and a
run's key is drawn from its seed id alone (``training.experiment``), so a seed id names
the same run in every directory that holds it: a pooled directory keeps its parts' ids
(``metrics.npz`` and the pooled config record them). The seed axis of a directory's
arrays lists its seeds in that order; the position on the axis (the seed index) stays
inside the code.
"""

from __future__ import annotations

from typing import Mapping, Sequence

from apfjax.errors import UserError
from apfjax.metric_names import SEED_IDS  # metrics.npz: (seeds,) int32, each seed-axis position's id


def of_config(cfg) -> list[int]:
    """The seed ids of a run of ``cfg`` (a ``config.Config``), in seed-axis order."""
    return list(range(cfg.train.seed, cfg.train.seed + cfg.train.seeds))


def index(ids: Sequence[int], seed_id: int, flag: str = "--seed") -> int:
    """The position of seed ``seed_id`` among ``ids``; ``UserError`` naming ``flag`` and
    the ids there are when it is not one of them."""
    ids = [int(i) for i in ids]
    if seed_id not in ids:
        raise UserError(f"{flag} {seed_id} is not a seed of this run; allowed: {shown(ids)} (seed ids: "
                        "train.seed onwards)")
    return ids.index(seed_id)


def shown(ids: Sequence[int]) -> str:
    """'2..5' for consecutive ids, else '2, 3, 7' (or the one id)."""
    ids = [int(i) for i in ids]
    if len(ids) >= 2 and ids == list(range(ids[0], ids[0] + len(ids))):
        return f"{ids[0]}..{ids[-1]}"
    return ", ".join(map(str, ids))


def of_raw_config(raw: Mapping | None) -> list[int] | None:
    """Seed ids from a config.yaml mapping: a pooled directory's ``pooled_from`` parts in
    order, else ``train.seed`` onwards for ``train.seeds``; None if it says neither."""
    if not isinstance(raw, Mapping):
        return None
    parts = raw.get("pooled_from")
    try:
        if isinstance(parts, list) and parts:
            return [i for p in parts for i in range(int(p["train.seed"]), int(p["train.seed"]) + int(p["train.seeds"]))]
        train = raw.get("train") or {}
        if "seeds" in train:
            first = int(train.get("seed", 0))
            return list(range(first, first + int(train["seeds"])))
    except (KeyError, TypeError, ValueError):
        return None
    return None


def of_metrics(metrics: Mapping, fallback: Sequence[int] | None, n_seeds: int) -> list[int]:
    """The seed ids of a run directory's seed axis (``n_seeds`` long): its metrics.npz's
    ``seed_ids``; for a file written without them, ``fallback`` (the ids its config
    gives: ``of_config``, ``of_raw_config``) if that has ``n_seeds``; else 0 … n_seeds−1."""
    if SEED_IDS in metrics:
        return [int(i) for i in metrics[SEED_IDS]]
    return list(fallback) if fallback is not None and len(fallback) == n_seeds else list(range(n_seeds))
