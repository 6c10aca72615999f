"""Process-wide settings, applied on ``import apfjax``: XLA flags and the compile cache.

- GPU determinism, by APFJAX_GPU_DETERMINISTIC:
  ``1`` (default) sets ``--xla_gpu_deterministic_ops=true``: deterministic scatter and
  GEMM kernels, and no autotuning, so a fresh compile picks the same kernels;
  ``autotuned`` sets ``--xla_gpu_exclude_nondeterministic_ops=true``: the same
  deterministic kernels, but XLA autotunes among them (faster; a fresh compile may
  pick other kernels, hence other last bits); ``0`` sets neither. A determinism flag
  already in XLA_FLAGS wins.
- JAX's persistent compilation cache in ~/.cache/apfjax/jax (APFJAX_CACHE_DIR to move
  it, empty to disable): a repeated CLI run skips the tens of seconds of compile.

Both travel as environment variables (XLA_FLAGS, JAX_COMPILATION_CACHE_DIR,
JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS), so importing apfjax does not import JAX,
and subprocesses inherit the same settings.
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
DEFAULT_CACHE = os.path.join(os.path.expanduser("~"), ".cache", "apfjax", "jax")
CACHE_MIN_COMPILE_S = "2.0"  # programs that compile faster are not worth a cache entry


def apply_before_jax() -> None:
    """Set XLA_FLAGS and the compile cache. ``import apfjax`` calls it; calling it
    again changes nothing. XLA reads XLA_FLAGS once, when JAX starts its first backend
    (importing JAX does not start one), so it must run before any JAX computation.

    A bad APFJAX_GPU_DETERMINISTIC stops the process with one line and status 2."""
    flags = os.environ.get("XLA_FLAGS", "")
    mode = os.environ.get("APFJAX_GPU_DETERMINISTIC", "1")
    if mode not in GPU_DETERMINISM:
        print(f"APFJAX_GPU_DETERMINISTIC={mode!r} is not allowed; allowed values: {sorted(GPU_DETERMINISM)}",
              file=sys.stderr)
        raise SystemExit(2)
    user_set = "xla_gpu_deterministic_ops" in flags or "xla_gpu_exclude_nondeterministic_ops" in flags
    if GPU_DETERMINISM[mode] and not user_set:
        os.environ["XLA_FLAGS"] = f"{flags} {GPU_DETERMINISM[mode]}".strip()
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


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # the checkout
SOURCE_PARTS = ("apfjax", "envs", "run.py", "pyproject.toml")


def source_digest(root: str | None = None) -> str:
    """sha256 (16 hex digits) over the paths and bytes of the code a run executes:
    every file under apfjax/ and envs/ (but caches), run.py and pyproject.toml.

    Unlike the git commit it names the tree that actually ran, also in a copy whose
    git metadata is stale or missing; compare it with this function in a checkout."""
    import hashlib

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


def record_command(out_dir: str, argv) -> None:
    """Write OUT/command.txt: the command line, the git commit, the source digest
    (``source_digest``) and XLA_FLAGS, so the run directory (with its config.yaml)
    says how to rerun it and with which code."""
    from apfjax.io_utils import write_text

    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    os.makedirs(out_dir, exist_ok=True)
    lines = [
        "# rerun: python run.py --config " + os.path.join(out_dir, "config.yaml") + " --out NEW_DIR",
        "command: " + " ".join([os.path.basename(sys.executable)] + list(argv)),
        f"commit: {commit}{' (with uncommitted changes)' if dirty else ''}",
        f"source digest: {source_digest()}  (python -c 'from apfjax.settings import source_digest;"
        " print(source_digest())' in a checkout gives the same for the same code)",
        f"XLA_FLAGS: {os.environ.get('XLA_FLAGS', '')}",
    ]
    write_text(os.path.join(out_dir, "command.txt"), "\n".join(lines) + "\n")


def device_label() -> str:
    """'<platform>:<device kind>' of the first device, as the benchmarks report it."""
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d)}"


def device_slug(n_devices: int = 1) -> str:
    """``device_label`` as a file-name part: 'cpu', 'nvidia_h100_80gb_hbm3'; '_xN' for N devices."""
    import re

    import jax

    d = jax.devices()[0]
    name = "cpu" if d.platform == "cpu" else re.sub(r"[^a-z0-9]+", "_", str(d.device_kind).lower()).strip("_")
    return name + (f"_x{n_devices}" if n_devices > 1 else "")
