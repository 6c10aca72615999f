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


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the checkout


def device_label() -> str:
    """``provenance.device_label``, kept under this name for the benchmarks."""
    from apfjax.provenance import device_label

    return device_label()
