"""What the host loop shows and how it stops: the progress bar, its per-agent line,
messages, and Ctrl-C handling that never interrupts a save."""

from __future__ import annotations

import signal
import sys
import threading
import time

from apfjax.errors import Interrupted


def say(message: str) -> None:
    """One line for the user on stderr."""
    print(f"[apfjax] {message}", file=sys.stderr, flush=True)


class SigintGuard:
    """While active, Ctrl-C raises ``Interrupted`` at once, except during a save: then
    the save (checkpoint, metrics, run info) completes first. The loop sets ``saving``
    around a save, ``saved`` to the episodes on disk after it, and raises
    ``Interrupted`` itself when ``requested``."""

    def __init__(self):
        self.saving = False
        self.requested = False
        self.saved: int | None = None

    def __enter__(self):
        self.active = threading.current_thread() is threading.main_thread()
        if self.active:
            self.previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self.active:
            signal.signal(signal.SIGINT, self.previous)

    def _handler(self, signum, frame):
        if self.saving:
            self.requested = True
        else:
            raise Interrupted(self.saved)


class Bar:
    """tqdm bar: says 'compiling' during the first chunk; ETA from later chunks only;
    the per-agent figures name the episodes they average."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.bar = None
        self.done_first = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="ep", file=sys.stderr, dynamic_ncols=True, mininterval=0,
                            desc="compiling + first chunk",
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} ep [{elapsed}{postfix}]")

    def chunk(self, n: int, done: int, text: str) -> None:
        if self.bar is None:
            return
        now = time.time()
        if self.done_first is None:
            self.done_first, self.t_first, eta = done, now, "ETA after the next chunk"
        else:
            rate = (done - self.done_first) / max(now - self.t_first, 1e-9)
            eta = f"ETA {hms((self.bar.total - done) / rate)} ({rate:.2f} ep/s)"
        self.bar.set_description_str("training", refresh=False)
        self.bar.set_postfix_str(f"{eta} | last {n} ep: {text}", refresh=False)
        self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def hms(seconds: float) -> str:
    """Seconds as m:ss, or h:mm:ss from an hour on."""
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def chunk_text(layout, chunk: dict) -> str:
    """Per agent of ``layout`` (an ``experiment.Layout``): mean env return and success
    rate over the chunk's episodes (``chunk``: arrays (episodes, runs))."""
    parts = []
    for name in layout.agents:
        runs = [r for r in range(layout.n_runs) if layout.index(r)[1] == name]
        ret, succ = chunk["env_return"][:, runs].mean(), chunk["success"][:, runs].mean()
        parts.append(f"{name} R={ret:.1f} success={100 * succ:.0f}%")
    return " | ".join(parts)
