"""The code a run executes: the checkout's root and the digest of its source files
(no JAX, no other apfjax module)."""

from __future__ import annotations

import hashlib
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the checkout
SOURCE_PARTS = ("apfjax", "envs", "run.py", "pyproject.toml")


def source_digest(root: str | None = None) -> str:
    """sha256 (16 hex digits) over the paths and bytes of the code a run executes:
    every file under apfjax/ and envs/ (but caches), run.py and pyproject.toml.

    Unlike the git commit it names the tree that actually ran, also in a copy whose
    git metadata is stale or missing; compare it with this function in a checkout."""
    root = root or ROOT
    files = []
    for part in SOURCE_PARTS:
        top = os.path.join(root, part)
        if os.path.isfile(top):
            files.append(part)
        for folder, dirs, names in os.walk(top):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            files += [os.path.relpath(os.path.join(folder, n), root) for n in names if not n.endswith(".pyc")]
    h = hashlib.sha256()
    for rel in sorted(files):
        with open(os.path.join(root, rel), "rb") as f:
            h.update(rel.encode() + b"\0" + f.read() + b"\0")
    return h.hexdigest()[:16]
