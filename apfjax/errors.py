"""The exceptions a command ends with on purpose.

The command line prints a ``UserError`` (a mistake in the command's input) as its
one-line message and exits with status 2, ``TrainingDiverged`` in one line with
status 3, and stops on ``Interrupted`` with status 130; any other exception is a bug
and keeps its traceback.
"""


class UserError(ValueError):
    """A bad input (config, path, flag): the message names it and what is allowed."""


class Interrupted(Exception):
    """Ctrl-C during training: it stopped after finishing any checkpoint save under way.
    ``episodes_saved``: episodes in the newest checkpoint (None if this command saved
    none); ``checkpointed``: for a sweep, its command's run directories that hold a
    checkpoint (set by ``sweep.run_sweep`` and ``cluster.run_sweep``)."""

    def __init__(self, episodes_saved: int | None):
        super().__init__(episodes_saved)
        self.episodes_saved = episodes_saved
        self.checkpointed: list[str] = []


class TrainingDiverged(RuntimeError):
    """A loss or return became NaN/inf: training stopped. The message is one line naming
    the agent, seed id and episode, and what the run directory keeps; ``out``: that
    directory. The command line prints it and exits with status 3."""

    def __init__(self, message: str, out: str | None = None):
        super().__init__(message)
        self.out = out
