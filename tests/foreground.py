"""Start a command as a terminal starts a foreground job, so that a test can press
Ctrl-C (send SIGINT) to it.

A shell without job control starts a background command (``cmd &``) with SIGINT
ignored, and an ignored signal stays ignored through ``exec``; Python then installs
no KeyboardInterrupt handler. So when the suite itself runs in such a background job,
a plain ``subprocess.Popen`` would give a child that never sees the test's Ctrl-C. The
launcher below sets SIGINT back to its default before it execs the command."""

from __future__ import annotations

import subprocess
import sys

_LAUNCHER = "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); os.execv(sys.argv[1], sys.argv[1:])"


def popen(cmd: list, **kwargs) -> subprocess.Popen:
    """``subprocess.Popen(cmd, **kwargs)`` with SIGINT at its default in the child;
    ``cmd[0]`` is an executable's path."""
    return subprocess.Popen([sys.executable, "-c", _LAUNCHER, *map(str, cmd)], **kwargs)
