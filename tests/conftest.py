"""Shared test setup.

pytest's worker processes and the subprocesses their tests start share one persistent
compile cache through APFJAX_CACHE_DIR, so the same program compiles once per test
run. It must be set before apfjax is imported: ``import apfjax`` applies it (and the
XLA flags).
"""

import os
import tempfile

# mujoco picks its OpenGL backend when first imported: headless EGL for the render tests
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("APFJAX_CACHE_DIR", os.path.join(tempfile.gettempdir(), "apfjax-test-cache"))

import apfjax  # noqa: E402,F401
