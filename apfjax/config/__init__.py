"""Typed, frozen experiment config: ``schema.py`` (the sections, each field's checks
and meaning, ``Config`` and its mapping form), ``loader.py`` (YAML files, ``extends``,
``--set`` overrides) and ``compare.py`` (differences, resume rules, the program and
batch keys). Importing it loads no JAX: the agent registry is read when a config is
built."""

from apfjax.config.compare import (  # noqa: F401
    RESUME_ALLOWED, RESUME_FREE, REPORT_ONLY, batch_key, changes, differences, flat, program_key, resume_conflicts,
    show, static_part, vmappable_fields,
)
from apfjax.config.loader import (  # noqa: F401
    Loader, dump, load, parse_overrides, read_mapping, read_yaml_file, yaml_load,
)
from apfjax.config.schema import (  # noqa: F401
    FIXED, SECTIONS, AgentConfig, APFConfig, Config, ConfigError, EnvConfig, ReportConfig, TrainConfig,
    checked_section, compaction_schedule_ok, deep_merge, default, from_dict, own_section, registry, run_name,
    set_dotted, to_dict,
)
