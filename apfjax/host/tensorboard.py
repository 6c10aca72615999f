"""TensorBoard event files of a run's per-episode metrics, through tensorboardX (the
optional ``[tb]`` extra: a pure-Python writer that needs protobuf, not TensorFlow or
torch).

Layout under the ``--tensorboard`` directory (one TensorBoard "run" per folder):

  <agent>/mean/        each metric's mean over the agent's seeds, per episode
  <agent>/seed_<s>/    each metric of seed s, per episode

Every folder holds the metric names as tags (e.g. ``env_return``), so one chart per
metric overlays agents and seeds; an agent without APF has no ``apf_loss`` and
``apf_updates``. TensorBoard's run filter (e.g. ``mean``) picks the curves to show.
The step of a scalar is its episode index (0-based, as in metrics.csv). Events are written from the host between chunks of training, never
from jitted code. A resumed run starts new event files whose first event tells
TensorBoard to drop the older files' events from its first episode on, so episodes
trained again after a fall-back to an older checkpoint are shown once.
"""

from __future__ import annotations

import os
import time

import numpy as np

from apfjax.errors import UserError

PACKAGE = "tensorboardX"


def check_available(flag: str = "--tensorboard") -> None:
    """Raise ``UserError`` in one line if the writer package is not installed."""
    try:
        import tensorboardX  # noqa: F401
    except ImportError:
        raise UserError(f"{flag} needs {PACKAGE}, which is not installed (pip install 'apfjax[tb]'); allowed: "
                        f"{flag} once it is, or no {flag}") from None


def check_directory(directory: str, agents, resume: bool, flag: str = "--tensorboard") -> None:
    """Before anything is written: ``directory`` must not be a file, and a new run's
    must not hold another run's curves of the same agents (they would mix)."""
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise UserError(f"{flag} {directory} is a file; allowed: a directory")
    taken = [a for a in agents if os.path.isdir(os.path.join(directory, a))]
    if taken and not resume:
        raise UserError(f"{flag} {directory} already holds event files of {', '.join(taken)} (another run's); "
                        "allowed: a new directory, or the run's own with --resume")


class RunWriter:
    """Event files of one run directory's agents × seeds under ``directory``.

    ``agents``: the run's agent names; ``seed_labels``: the seeds as shown; ``names``:
    per agent, the metrics to write; ``first_episode``: the first episode this writer will get
    (> 0 for a resumed run: older events from it on are purged)."""

    def __init__(self, directory: str, agents, seed_labels, names, first_episode: int = 0):
        from tensorboardX import FileWriter
        from tensorboardX.proto.event_pb2 import Event, SessionLog

        self.names, self.n_seeds = [tuple(n) for n in names], len(seed_labels)
        folders = [[os.path.join(directory, a, "mean")] + [os.path.join(directory, a, f"seed_{s}")
                                                             for s in seed_labels] for a in agents]
        # one queue entry per episode and folder, flushed after every chunk; the suffix
        # keeps a resume within the same second from reusing an older file's name
        suffix = f".episode{first_episode}"
        self.writers = [[FileWriter(f, max_queue=1000, flush_secs=3600, filename_suffix=suffix) for f in row]
                        for row in folders]
        if first_episode > 0:
            for w in self._all():
                w.add_event(Event(step=first_episode, file_version="brain.Event:2"))
                w.add_event(Event(step=first_episode, session_log=SessionLog(status=SessionLog.START)))

    def _all(self):
        return [w for row in self.writers for w in row]

    def write(self, metrics: dict, start: int, stop: int) -> None:
        """Episodes [start, stop) of ``metrics`` (arrays (agents, seeds, >= stop)), then flush."""
        from tensorboardX.proto.summary_pb2 import Summary

        wall = time.time()
        every = sorted({k for names in self.names for k in names})
        arrays = {k: np.asarray(metrics[k][..., start:stop], np.float64) for k in every}
        means = {k: v.mean(axis=1) for k, v in arrays.items()}
        for a, (row, names) in enumerate(zip(self.writers, self.names)):
            for e in range(stop - start):
                values = [(row[0], means, (a, e))] + [(row[1 + s], arrays, (a, s, e)) for s in range(self.n_seeds)]
                for writer, source, index in values:
                    summary = Summary(value=[Summary.Value(tag=k, simple_value=float(source[k][index]))
                                             for k in names])
                    writer.add_summary(summary, global_step=start + e, walltime=wall)
        for w in self._all():
            w.flush()

    def close(self) -> None:
        for w in self._all():
            w.close()
