"""Process-wide settings for the CLI and benchmarks: XLA flags and the compile cache.

- GPU determinism, by APFJAX_GPU_DETERMINISTIC:
  ``1`` (default) sets ``--xla_gpu_deterministic_ops=true``: deterministic scatter and
  GEMM kernels, and no autotuning, so a fresh compile picks the same kernels;
  ``autotuned`` sets ``--xla_gpu_exclude_nondeterministic_ops=true``: the same
  deterministic kernels, but XLA autotunes among them (faster; a fresh compile may
  pick other kernels, hence other last bits); ``0`` sets neither.
- JAX's persistent compilation cache in ~/.cache/apfjax/jax (APFJAX_CACHE_DIR to move
  it, empty to disable): a repeated CLI run skips the tens of seconds of compile.
"""

from __future__ import annotations

import os
import subprocess
import sys

GPU_DETERMINISM = {
    "1": "--xla_gpu_deterministic_ops=true",
    "autotuned": "--xla_gpu_exclude_nondeterministic_ops=true",
    "0": "",
}


def apply_before_jax() -> None:
    """Call before JAX starts a backend (XLA reads XLA_FLAGS once)."""
    flags = os.environ.get("XLA_FLAGS", "")
    mode = os.environ.get("APFJAX_GPU_DETERMINISTIC", "1")
    if mode not in GPU_DETERMINISM:
        raise ValueError(f"APFJAX_GPU_DETERMINISTIC={mode!r}: allowed values are {sorted(GPU_DETERMINISM)}")
    user_set = "xla_gpu_deterministic_ops" in flags or "xla_gpu_exclude_nondeterministic_ops" in flags
    if GPU_DETERMINISM[mode] and not user_set:
        os.environ["XLA_FLAGS"] = f"{flags} {GPU_DETERMINISM[mode]}".strip()
    cache = os.environ.get("APFJAX_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "apfjax", "jax"))
    import jax

    if cache:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 2.0)


def record_command(out_dir: str, argv) -> None:
    """Write OUT/command.txt: the command line, the git commit and XLA_FLAGS, so the
    run directory (with its config.yaml) says how to rerun it."""
    from apfjax.io_utils import write_text

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    os.makedirs(out_dir, exist_ok=True)
    lines = [
        "# rerun: python run.py --config " + os.path.join(out_dir, "config.yaml") + " --out NEW_DIR",
        "command: " + " ".join([os.path.basename(sys.executable)] + list(argv)),
        f"commit: {commit}{' (with uncommitted changes)' if dirty else ''}",
        f"XLA_FLAGS: {os.environ.get('XLA_FLAGS', '')}",
    ]
    write_text(os.path.join(out_dir, "command.txt"), "\n".join(lines) + "\n")


def device_label() -> str:
    """'<platform>:<device kind>' of the first device, as the benchmarks report it."""
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d)}"
