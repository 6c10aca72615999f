"""Where a run's numbers came from: the code (source digest, git commit), the command
lines that wrote the directory (``command.txt``'s text), the device, and the run's
timings over all its segments (``run_info.json``'s). The files themselves are
``apfjax.run_files``'.
"""

from __future__ import annotations

import contextlib
import os
import platform
import subprocess
import sys
import time

from apfjax import run_files
from apfjax.source import ROOT, source_digest  # noqa: F401 (source_digest: part of this module's API)

COMPILE_EVENTS = "/jax/core/compile/"  # jax.monitoring events: tracing, lowering, XLA compile


def git_commit() -> str:
    """HEAD of the checkout, with a note when the tree has uncommitted changes."""
    try:
        commit = subprocess.run(["git", "-C", ROOT, "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "unknown", ""
    return commit + (" (with uncommitted changes)" if dirty else "")


def device_label() -> str:
    """'<platform>:<device kind>' of the first device, as the benchmarks report it."""
    from apfjax import settings

    settings.apply_before_jax()  # if JAX starts here, it starts with the project's flags
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', d)}"


def device_slug(n_devices: int = 1) -> str:
    """``device_label`` as a file-name part: 'cpu', 'nvidia_h100_80gb_hbm3'; '_xN' for N devices."""
    import re

    from apfjax import settings

    settings.apply_before_jax()
    import jax

    d = jax.devices()[0]
    name = "cpu" if d.platform == "cpu" else re.sub(r"[^a-z0-9]+", "_", str(d.device_kind).lower()).strip("_")
    return name + (f"_x{n_devices}" if n_devices > 1 else "")


def command_line(argv) -> str:
    """The command as typed: ``python run.py ...`` (argv[0] as given, relative if it was)."""
    return " ".join([os.path.basename(sys.executable), *map(str, argv)])


_launched: float | None = None  # the command line's start (``mark_launch``), seconds since the epoch


def mark_launch(at: float | None) -> None:
    """Note when the command started (the CLI does, first thing), for ``started:``;
    None forgets it (the command has returned)."""
    global _launched
    _launched = at


def launch_time() -> float:
    """When the command started (``mark_launch``), else now: the start of a library call."""
    return time.time() if _launched is None else _launched


RERUN_RUN = "python run.py --config DIR/config.yaml --out NEW_DIR"
RERUN_SWEEP = "python run.py sweep DIR/sweep.yaml --out NEW_DIR"


def command_text(argv, rerun: str = RERUN_RUN, previous: str | None = None, started: float | None = None,
                 device: str | None = None) -> str:
    """Text of ``command.txt``: how to rerun from this directory's own files, then one
    block per command that wrote to it (the command line, when it started (``started``,
    default ``launch_time()``), commit, source digest, device (``device``, default this
    process's first JAX device), XLA_FLAGS). ``previous`` (the file so far) keeps the
    earlier blocks."""
    started = launch_time() if started is None else started
    block = [
        f"command: {command_line(argv)}",
        f"started: {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime(started))}",
        f"commit: {git_commit()}",
        f"source digest: {source_digest()}  (python -c 'from apfjax.host.provenance import source_digest;"
        " print(source_digest())' in a checkout gives the same for the same code)",
        f"device: {device_label() if device is None else device}",
        f"XLA_FLAGS: {os.environ.get('XLA_FLAGS', '')}",
    ]
    if previous:
        return previous.rstrip("\n") + "\n\n" + "\n".join(block) + "\n"
    head = [f"# rerun: {rerun}   (DIR = the directory holding this file)",
            "# below: each command that wrote to this directory, oldest first"]
    return "\n".join(head + [""] + block) + "\n"


def record_command(out_dir: str, argv, rerun: str = RERUN_RUN, started: float | None = None,
                   device: str | None = None) -> None:
    """Write ``out_dir``'s command.txt, appending a block if it exists (a resume, a report)."""
    run_files.write_command(out_dir, command_text(argv, rerun, run_files.read_command(out_dir), started, device))


class CompileClock:
    """Seconds JAX has spent tracing, lowering and compiling (or loading compiled code
    from the persistent cache) since this process started, from ``jax.monitoring``."""

    _total = 0.0
    _installed = False

    @classmethod
    def seconds(cls) -> float:
        if not cls._installed:
            import jax

            jax.monitoring.register_event_duration_secs_listener(cls._listen)
            cls._installed = True
        return cls._total

    @classmethod
    def _listen(cls, event: str, duration: float, **_) -> None:
        if event.startswith(COMPILE_EVENTS):
            cls._total += duration


class SegmentClock:
    """A segment's wall time from its start (this object's creation), split three ways,
    the ``seconds`` of run_info.json: ``compile``, the time JAX spent tracing, lowering
    and compiling programs or loading them from the persistent compile cache
    (``CompileClock``); ``greedy``, the greedy evaluation of the final policies, its
    compile aside (timed with ``greedy_evaluation``); ``train``, the rest: the chunks
    of episodes and the checkpoints between them. The runner reads it before each
    checkpoint, which records it, so the last checkpoint's save and the files written
    after it are not counted (well under a second for the smoke run)."""

    def __init__(self):
        self._start, self._compiled = time.time(), CompileClock.seconds()
        self._greedy = 0.0

    @contextlib.contextmanager
    def greedy_evaluation(self):
        start, compiled = time.time(), CompileClock.seconds()
        try:
            yield
        finally:
            self._greedy += (time.time() - start) - (CompileClock.seconds() - compiled)

    def seconds(self) -> dict:
        """{compile, train, greedy}: seconds so far; they add up to the wall time."""
        compile_s = CompileClock.seconds() - self._compiled
        wall = time.time() - self._start
        return {"compile": compile_s, "train": wall - compile_s - self._greedy, "greedy": self._greedy}


TIMED = ("compile", "train", "greedy")  # the keys of ``seconds``


def segment_seconds(segment: dict) -> dict:
    """A segment's ``seconds`` ({compile, train, greedy}). A segment recorded without
    them has ``wall_s`` (its training loop, compile included), ``compile_s`` (that
    loop's compile) and ``greedy_evaluation_s`` (the greedy evaluation, its compile
    included): they give the same split, the greedy evaluation's compile in ``greedy``."""
    given = segment.get("seconds")
    if isinstance(given, dict):
        return {k: float(given.get(k) or 0.0) for k in TIMED}
    compile_s = float(segment.get("compile_s") or 0.0)
    return {"compile": compile_s, "train": float(segment.get("wall_s") or 0.0) - compile_s,
            "greedy": float(segment.get("greedy_evaluation_s") or 0.0)}


def total_seconds(info: dict) -> dict | None:
    """run_info.json's ``seconds`` over all its segments (summed from the segments for a
    file written without them); None when it has neither."""
    if isinstance(info.get("seconds"), dict):
        return segment_seconds(info)
    segments = info.get("segments")
    if not segments:
        return None
    return _summed_seconds(segments)


def _summed_seconds(segments: list[dict]) -> dict:
    """The segments' ``seconds`` ({compile, train, greedy}), summed."""
    each = [segment_seconds(s) for s in segments]
    return {k: sum(s[k] for s in each) for k in TIMED}


SUMMED = ("wall_s", "compile_s", "loop_steps", "run_steps_taken", "run_steps_computed")


def environment(devices) -> dict:
    """What ran a segment: devices, backend, versions, code."""
    import jax

    return {
        "devices": [str(d) for d in devices],
        "backend": jax.default_backend(),
        "device_kind": device_label(),
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "jax": jax.__version__,
        "python": platform.python_version(),
        "source_digest": source_digest(),
    }


def run_info(segments: list[dict], runs: int, episodes_done: int) -> dict:
    """``run_info.json``: totals over every segment (a fresh start or a resume), the
    latest segment's environment, and the segments themselves (oldest first).

    Times, in seconds, in the file and in each segment: ``seconds`` {compile, train,
    greedy} (``SegmentClock``), ``wall_s`` (their sum) and ``compile_s`` (= ``seconds``'
    compile); per segment ``first_chunk_s_incl_compile`` (from the segment's start to
    its first chunk's metrics) and ``us_per_loop_step_after_first_chunk`` (the later
    chunks' wall time per loop step), the latest segment's of these in the file."""
    last = segments[-1]
    info = {k: sum(s.get(k) or 0 for s in segments) for k in SUMMED}
    info["seconds"] = _summed_seconds(segments)
    info.update({
        "episodes_done": episodes_done,
        "runs": runs,
        "segments_count": len(segments),
        "resumed": len(segments) > 1,
        "first_chunk_s_incl_compile": last.get("first_chunk_s_incl_compile"),
        "us_per_loop_step_after_first_chunk": last.get("us_per_loop_step_after_first_chunk"),
    })
    info.update({k: last[k] for k in ("devices", "backend", "device_kind", "xla_flags", "jax", "python")
                 if k in last})
    info["segments"] = segments
    return info


def write_run_info(out_dir: str, segments: list[dict], runs: int, episodes_done: int,
                   diverged: dict | None = None) -> None:
    """Write ``out_dir``'s run_info.json; the ``notes`` already there are kept.
    ``diverged`` (agent, seed id, episode): where training stopped on NaN/inf, which
    makes the directory one that can't be resumed (``rundir.found_run``)."""
    info = run_info(segments, runs, episodes_done)
    notes = run_files.read_run_info(out_dir).get("notes")
    if notes:
        info["notes"] = notes
    if diverged is not None:
        info["diverged"] = dict(diverged)
    run_files.write_run_info(out_dir, info)
