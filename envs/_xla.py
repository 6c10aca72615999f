"""XLA settings that must be in place before JAX starts its CPU backend.

MJX's unrolled body-tree code makes XLA:CPU's fusion emitters (jax >= 0.7) recompute
the same subexpressions many times: one vmapped ``mjx.kinematics`` call takes about
1 s instead of about 1 ms. Turning the emitters off gives identical numbers. GPU
backends ignore the flag, but jaxlib 0.11 removed it (and aborts on unknown flags),
so it is added only for jaxlib <= 0.10.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import warnings

CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
# jaxlib 0.10.x knows the flag; 0.11.2 removed it and aborts on unknown XLA flags.
_LAST_JAXLIB_WITH_FLAG = (0, 10)


def _jaxlib_knows_flag() -> bool:
    from importlib import metadata

    try:
        version = metadata.version("jaxlib")
    except metadata.PackageNotFoundError:
        return False
    parts = tuple(int(p) for p in version.split(".")[:2] if p.isdigit())
    return parts <= _LAST_JAXLIB_WITH_FLAG


def ensure_cpu_flag() -> None:
    """Add the CPU flag to ``XLA_FLAGS`` unless the user set that option already.

    XLA reads ``XLA_FLAGS`` once, when the first backend starts. If JAX already
    started it without the flag, warn: MJX on the CPU will then be ~1000x slower.
    """
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" in flags or not _jaxlib_knows_flag():
        return
    os.environ["XLA_FLAGS"] = f"{flags} {CPU_FLAG}".strip()
    if _backend_started():
        warnings.warn(
            "JAX's backend started before apfjax could set XLA_FLAGS="
            f"{CPU_FLAG}; MJX kinematics on the CPU will be very slow. Import envs "
            "or apfjax before running any JAX computation, or export the flag.",
            RuntimeWarning,
            stacklevel=3,
        )


def _backend_started() -> bool:
    bridge = sys.modules.get("jax._src.xla_bridge")
    return bool(getattr(bridge, "_backends", None))


def import_mjx():
    """Import ``mujoco.mjx`` without its 'Failed to import warp' lines on stdout, and
    install ``envs._mjx_patches`` (bitwise-equal, faster under GPU determinism)."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx  # noqa: PLC0415
    from envs import _mjx_patches  # noqa: PLC0415

    _mjx_patches.install()
    return mjx
