"""The greedy actors of a run at one of its checkpoints, for ``render``, ``export`` and
``evaluate --checkpoint K``.

A checkpoint holds the whole train state of a run directory's runs; this module reads
the state of step K and writes its actors in the ``actors.npz`` layout
(``policies.actors``) into a temporary directory, so that the commands read one format
whether the actors come from the end of training or from a checkpoint.
``train.keep_checkpoints`` says how many checkpoints stay on disk.
"""

from __future__ import annotations

import contextlib
import tempfile
from typing import Callable, Iterator

from apfjax import run_files
from apfjax.host import rundir


@contextlib.contextmanager
def actor_loader(run_dir: str, step: int | None) -> Iterator[Callable]:
    """A ``load(run_dir, agent, seed) -> actors.RunActor`` for the final actors
    (``step`` None: ``actors.load`` on the run's actors.npz) or for those of checkpoint
    ``step`` (valid inside the ``with`` block). Raises ``UserError`` in one line for a
    step that is not on disk or can't be read."""
    from apfjax.policies import actors as policy

    if step is None:
        yield policy.load
        return
    rundir.check_checkpoint(run_dir, step)
    with tempfile.TemporaryDirectory(prefix="apfjax-checkpoint-actors-") as folder:
        write_actors(run_dir, step, folder)
        yield lambda _run_dir, agent=None, seed=None: policy.load(folder, agent, seed)


def write_actors(run_dir: str, step: int, out_dir: str) -> None:
    """Write the greedy actors of checkpoint ``step`` of ``run_dir`` into ``out_dir``'s
    actors file, as the runner writes the final ones."""
    from apfjax.host import checkpoint, rundir_write
    from apfjax.training import programs
    from apfjax.training.experiment import make_layout

    cfg = run_files.read_config(run_dir)
    n_runs = len(cfg.agents) * cfg.train.seeds
    state = checkpoint.restore_state(run_files.checkpoint_dir(run_dir), step, programs.state_like(cfg, n_runs))
    rundir_write.write_actors(make_layout([cfg]), [out_dir], programs.program(cfg), state, step)


def checkpoint_meta(run_dir: str, step: int) -> dict:
    """What ``actors.pick`` needs of checkpoint ``step``'s actors (the file that
    ``actor_loader`` writes): the run's agents and seed ids, read from config.yaml
    without reading the checkpoint. Raises ``UserError`` for a step not on disk."""
    from apfjax import seeds

    rundir.check_checkpoint(run_dir, step)
    cfg = run_files.read_config(run_dir)
    return {"agents": list(cfg.agents), "seed_ids": seeds.of_config(cfg)}
