"""A reference of every config field, generated from the sections' dataclasses
(``config/schema.py``, the env's options, each registered agent's ``CONFIG``): dotted
key, type, default, allowed values and its meaning, the field's ``doc``
(``apfjax config --list``).
"""

from __future__ import annotations

import dataclasses

from apfjax import config
from apfjax.fields import bounds_text, type_name


def _allowed(f, key: str) -> str:
    meta = f.metadata
    if key == "agent.algorithm":
        return ", ".join(config.registry())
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
                "allowed": _allowed(f, key),
                "vmap": bool(f.metadata.get("vmap")),
                "meaning": f.metadata.get("doc", "").strip(),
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
