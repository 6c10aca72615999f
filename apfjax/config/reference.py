"""A reference of every config field, generated from the dataclasses in ``config.py``:
dotted key, type, default, allowed values and a one-line meaning (``apfjax config --list``).

A field's meaning is its ``doc`` metadata where it has one, else the line in
``MEANINGS`` below.
"""

from __future__ import annotations

import dataclasses

from apfjax import config
from apfjax.fields import bounds_text, type_name

MEANINGS = {
    "agent.algorithm": "off-policy learner",
    "agent.actor_hidden": "actor MLP hidden widths",
    "agent.critic_hidden": "critic MLP hidden widths",
    "agent.actor_lr": "actor Adam learning rate",
    "agent.critic_lr": "critic Adam learning rate",
    "agent.gamma": "discount factor",
    "agent.tau": "Polyak rate of the target networks",
    "agent.batch_size": "replay minibatch size",
    "agent.buffer_size": "replay buffer capacity, transitions",
    "agent.exploration": "exploration rule while training",
    "apf.potential_state": "input of the potential: tip position, or tip and goal",
    "apf.hidden": "potential MLP hidden widths",
    "apf.lr": "potential Adam learning rate",
    "apf.gamma_f": "discount of the shaping term F = gamma_f * phi(s') - phi(s)",
    "apf.queue_capacity": "trajectories kept for potential updates",
    "apf.good_fraction": "top fraction of the queue (by return) counted as good trajectories",
    "apf.good_batch": "good trajectories per potential update",
    "apf.bad_batch": "bad trajectories per potential update",
    "apf.min_trajectories": "trajectories in the queue before potential updates start",
    "apf.shaping": "collection: shape rewards when stored; update: re-shape each sampled batch",
    "train.seeds": "seeds per agent",
    "train.episodes": "episodes per run",
    "report.smooth_window": "moving-average window of the learning curves, episodes",
    "report.last_window": "final episodes averaged per seed for the comparison",
    "report.ttest_on": "the paper's t-test on the raw or the smoothed seed-averaged learning curves",
    "report.bootstrap_samples": "bootstrap resamples for confidence intervals",
    "report.ci": "confidence level of the intervals",
    "report.seed": "seed of the bootstrap",
}


def _allowed(f) -> str:
    meta = f.metadata
    if meta.get("choices"):
        return ", ".join(str(c) for c in meta["choices"])
    if type_name(f) == "bool":
        return "true, false"
    bounds = bounds_text(meta)
    if meta.get("words"):
        return " or ".join([bounds or "a number", *meta["words"]])
    if bounds:
        return bounds
    if type_name(f) == "tuple":
        return "list"
    return "any"


def _default_text(value) -> str:
    if isinstance(value, tuple):
        return "[" + ", ".join(str(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def fields() -> list[dict]:
    """One dict per field: key, type, default, allowed, vmap, meaning."""
    rows = []
    for section, cls in config.SECTIONS.items():
        for f in dataclasses.fields(cls):
            key = f"{section}.{f.name}"
            rows.append({
                "key": key,
                "type": type_name(f).replace(" | ", " or "),  # a table cell holds no "|"
                "default": _default_text(f.default),
                "allowed": _allowed(f),
                "vmap": bool(f.metadata.get("vmap")),
                "meaning": (f.metadata.get("doc") or MEANINGS.get(key, "")).strip(),
            })
    return rows


def as_text() -> str:
    """The reference as a Markdown table (one line per field)."""
    lines = [
        "| key | type | default | allowed | meaning |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in fields():
        per_run = " (may differ per run in one batch)" if r["vmap"] else ""
        lines.append(f"| {r['key']} | {r['type']} | {r['default']} | {r['allowed']} | {r['meaning']}{per_run} |")
    return "\n".join(lines) + "\n"
