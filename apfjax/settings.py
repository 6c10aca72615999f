"""Process-wide settings, applied on ``import apfjax``: XLA flags and the compile cache.

- GPU determinism, by APFJAX_GPU_DETERMINISTIC:
  ``1`` (default) sets ``--xla_gpu_deterministic_ops=true``: deterministic scatter and
  GEMM kernels, and no autotuning, so a fresh compile picks the same kernels;
  ``autotuned`` sets ``--xla_gpu_exclude_nondeterministic_ops=true``: the same
  deterministic kernels, but XLA autotunes among them (faster; a fresh compile may
  pick other kernels, hence other last bits); ``0`` sets neither. A determinism flag
  already in XLA_FLAGS wins.
- GPU command buffers (CUDA graphs), by APFJAX_GPU_COMMAND_BUFFER: ``default`` (the
  default) leaves XLA's own choice; ``off`` sets ``--xla_gpu_enable_command_buffer=``
  (every kernel launched on its own); ``loops`` adds the ``WHILE`` and ``CONDITIONAL``
  commands, so that a whole step loop, its body and the compaction branches can run
  as one graph. A command-buffer flag already in XLA_FLAGS wins.
- JAX's persistent compilation cache in ~/.cache/apfjax/jax (APFJAX_CACHE_DIR to move
  it, empty to disable): a repeated CLI run skips the tens of seconds of compile.

Both travel as environment variables (XLA_FLAGS, JAX_COMPILATION_CACHE_DIR,
JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS), so importing apfjax does not import JAX,
and subprocesses inherit the same settings.
"""

from __future__ import annotations

import os
import sys

GPU_DETERMINISM = {
    "1": "--xla_gpu_deterministic_ops=true",
    "autotuned": "--xla_gpu_exclude_nondeterministic_ops=true",
    "0": "",
}
COMMAND_BUFFER_TYPES = "FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN"  # XLA's default kinds of command
GPU_COMMAND_BUFFER = {
    "default": "",
    "off": "--xla_gpu_enable_command_buffer=",
    "loops": f"--xla_gpu_enable_command_buffer={COMMAND_BUFFER_TYPES},WHILE,CONDITIONAL",
}
DEFAULT_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "apfjax", "jax")
CACHE_MIN_COMPILE_S = "2.0"  # programs that compile faster are not worth a cache entry


def apply_before_jax() -> None:
    """Set XLA_FLAGS and the compile cache. ``import apfjax`` calls it; calling it
    again changes nothing. XLA reads XLA_FLAGS once, when JAX starts its first backend
    (importing JAX does not start one), so it must run before any JAX computation.

    A bad APFJAX_GPU_DETERMINISTIC or APFJAX_GPU_COMMAND_BUFFER stops the process
    with one line and status 2."""
    flags = os.environ.get("XLA_FLAGS", "")
    mode = os.environ.get("APFJAX_GPU_DETERMINISTIC", "1")
    if mode not in GPU_DETERMINISM:
        print(f"APFJAX_GPU_DETERMINISTIC={mode!r} is not allowed; allowed values: {sorted(GPU_DETERMINISM)}",
              file=sys.stderr)
        raise SystemExit(2)
    user_set = "xla_gpu_deterministic_ops" in flags or "xla_gpu_exclude_nondeterministic_ops" in flags
    if GPU_DETERMINISM[mode] and not user_set:
        flags = f"{flags} {GPU_DETERMINISM[mode]}".strip()
    graphs = os.environ.get("APFJAX_GPU_COMMAND_BUFFER", "default")
    if graphs not in GPU_COMMAND_BUFFER:
        print(f"APFJAX_GPU_COMMAND_BUFFER={graphs!r} is not allowed; allowed values: {sorted(GPU_COMMAND_BUFFER)}",
              file=sys.stderr)
        raise SystemExit(2)
    if GPU_COMMAND_BUFFER[graphs] and "xla_gpu_enable_command_buffer" not in flags:
        flags = f"{flags} {GPU_COMMAND_BUFFER[graphs]}".strip()
    if flags != os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = flags
    # APFJAX_CACHE_DIR decides when set (empty: no cache, also in subprocesses that
    # inherit a parent's JAX_COMPILATION_CACHE_DIR); unset, a user's JAX_* setting wins.
    cache = os.environ.get("APFJAX_CACHE_DIR")
    if cache is None:
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", DEFAULT_CACHE)
    elif cache:
        os.environ["JAX_COMPILATION_CACHE_DIR"] = cache
    else:
        os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", CACHE_MIN_COMPILE_S)
    if "jax" in sys.modules:  # JAX read the environment at its import: tell it directly
        import jax

        jax.config.update("jax_compilation_cache_dir", os.environ.get("JAX_COMPILATION_CACHE_DIR"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs",
                          float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


# ``settings.source_digest`` is the name older run directories' command.txt give
from apfjax.source import ROOT, source_digest  # noqa: E402,F401
