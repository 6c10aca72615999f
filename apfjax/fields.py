"""The config field helper shared by ``config.py``, the agent modules and the env's options.

A field's metadata says how it is checked and whether it is *vmappable*: a number
that may differ between the runs of one jitted call (it then travels in the per-run
``hparams.HyperParams`` pytree, as float32, or int32 for an int field). Every other
field is static: it fixes shapes or the program's structure.

The helper and its checks are defined beside the env's options (``envs/options.py``),
which import nothing of apfjax, so that the env and the config check a field alike.
"""

from __future__ import annotations

from envs.options import bounds_text, field_problem, number_type, setting, type_name

__all__ = ["bounds_text", "field_problem", "number_type", "setting", "type_name"]
