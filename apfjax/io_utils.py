"""Atomic file writes: a reader never sees a half-written file (the run directory's
files, reports, comparisons, exports and benchmark results all go through here)."""

from __future__ import annotations

import contextlib
import os
import tempfile


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; rename it over ``path`` on success.

    Readers never see a half-written file: the temporary file is in the same
    directory (same filesystem), where ``os.replace`` is atomic.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)  # mkstemp makes 0600; give the mode a plain open() would
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text(path: str, text: str) -> None:
    with atomic_path(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)


def write_json(path: str, obj, **dumps_kwargs) -> None:
    """``obj`` as indented JSON, atomically (run info, comparisons, benchmark results)."""
    import json

    write_text(path, json.dumps(obj, indent=2, **dumps_kwargs))
