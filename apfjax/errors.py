"""The one exception type for mistakes in a command's input.

The command line prints a ``UserError`` as its one-line message and exits with
status 2; any other exception is a bug and keeps its traceback.
"""


class UserError(ValueError):
    """A bad input (config, path, flag): the message names it and what is allowed."""


class Interrupted(Exception):
    """Ctrl-C during training: it stopped after finishing any checkpoint save under way.
    ``episodes_saved``: episodes in the newest checkpoint (None if this command saved none)."""

    def __init__(self, episodes_saved: int | None):
        super().__init__(episodes_saved)
        self.episodes_saved = episodes_saved
