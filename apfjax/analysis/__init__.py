"""Post-training analysis: statistics, figures and the markdown report (no jax;
``work``, the compaction replay, is the one module that loads it).

Submodules are imported on first use: eager imports here would make
`python -m apfjax.analysis.report` load report.py twice (runpy warns about that).
"""
import importlib

__all__ = ["endpoints", "markdown", "plots", "report", "stats", "work", "write_report"]


def __getattr__(name):
    if name in ("endpoints", "markdown", "plots", "report", "stats", "work"):
        return importlib.import_module(f"{__name__}.{name}")
    if name == "write_report":
        return importlib.import_module(f"{__name__}.report").write_report
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
