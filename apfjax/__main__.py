"""``python -m apfjax``: the command line (see ``apfjax/cli.py``)."""

from apfjax.cli import main

raise SystemExit(main())
