"""The one exception type for mistakes in a command's input.

The command line prints a ``UserError`` as its one-line message and exits with
status 2; any other exception is a bug and keeps its traceback.
"""


class UserError(ValueError):
    """A bad input (config, path, flag): the message names it and what is allowed."""
