"""What a run shows while it trains, written from the host after every chunk's
checkpoint: the chunk's rows of ``metrics.csv`` (so ``tail -f metrics.csv`` follows
the run) and, with ``--tensorboard DIR``, TensorBoard scalars (``host/tensorboard.py``).

The first chunk of a command writes metrics.csv anew from the metrics restored with
the checkpoint plus the chunk (so a resume that fell back to an older checkpoint leaves
no rows of episodes it trains again); later chunks append. At the end of training the
runner rewrites the file sorted by agent, seed and episode, the same file whether the
run was interrupted and resumed or not.
"""

from __future__ import annotations

from apfjax import run_files, seeds
from apfjax.config import Config

# EpisodeMetrics fields that TensorBoard shows; ``finite`` is true in every saved episode.
NOT_SHOWN = ("finite",)
# Fields of the potential alone: an agent without APF has none (they would be all 0).
APF_ONLY = ("apf_loss", "apf_updates")


class ChunkLog:
    """The live files of one run directory ``out`` of ``cfg``; ``tensorboard``: the
    directory for its event files, or None."""

    def __init__(self, out: str, cfg: Config, tensorboard: str | None = None):
        self.out, self.cfg, self.tensorboard = out, cfg, tensorboard
        self.written: int | None = None  # episodes in metrics.csv so far (None: not yet written by this command)
        self.writer = None

    def chunk(self, metrics: dict, start: int, stop: int) -> None:
        """Episodes [start, stop) have just been saved; ``metrics``: the directory's
        arrays (agents, seeds, >= stop) of every EpisodeMetrics field."""
        run_files.append_metrics_csv(self.out, self.cfg.agents, metrics, self.written or 0, stop,
                                     seed_ids=seeds.of_config(self.cfg))
        self.written = stop
        if self.tensorboard is None:
            return
        if self.writer is None:
            from apfjax.host.tensorboard import RunWriter

            labels = seeds.of_config(self.cfg)  # the seed ids
            shown = [k for k in metrics if k not in NOT_SHOWN]
            names = [[k for k in shown if apf or k not in APF_ONLY] for apf in self.cfg.train.apf]
            self.writer = RunWriter(self.tensorboard, self.cfg.agents, labels, names, first_episode=start)
        self.writer.write(metrics, start, stop)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
