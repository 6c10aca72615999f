"""The config field helper shared by ``config.py`` and the agent modules.

A field's metadata says how it is checked and whether it is *vmappable*: a number
that may differ between the runs of one jitted call (it then travels in the per-run
``hparams.HyperParams`` pytree, as float32, or int32 for an int field). Every other
field is static: it fixes shapes or the program's structure.
"""

from __future__ import annotations

from dataclasses import field


def setting(default, *, vmap: bool = False, choices=None, low=None, high=None, low_open: bool = False,
            words: tuple = (), doc: str = ""):
    """A dataclass field with its checks: ``choices`` (allowed values), ``low``/``high``
    (inclusive bounds; ``low_open`` makes the lower one strict), ``words`` (strings
    allowed besides a number, e.g. ("auto",), for a field typed ``int | str``), ``doc``
    (a short note)."""
    meta = {"vmap": vmap, "choices": choices, "low": low, "high": high, "low_open": low_open, "words": words,
            "doc": doc}
    return field(default=default, metadata=meta)


def type_name(f) -> str:
    """A dataclass field's type as a name ("float", "int", "int | str", ...), whether
    the module declaring it uses string annotations or not."""
    return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))


def number_type(f) -> str:
    """The numeric part of a field's type: "int" for ``int | str`` (a number or one of
    its ``words``), else ``type_name``."""
    return type_name(f).split("|")[0].strip()
