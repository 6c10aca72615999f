"""Shared test setup.

``import envs`` first: it sets XLA_FLAGS (the XLA:CPU flag MJX needs) before JAX
starts. Tests that start subprocesses share a persistent compile cache with this
process through APFJAX_CACHE_DIR, so the same program compiles once per session.
"""

import os
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
# mujoco picks its OpenGL backend when first imported: headless EGL for the render tests
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("APFJAX_CACHE_DIR", os.path.join(tempfile.gettempdir(), "apfjax-test-cache"))

import envs  # noqa: E402,F401
from apfjax import settings  # noqa: E402

settings.apply_before_jax()
