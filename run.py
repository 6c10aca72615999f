#!/usr/bin/env python3
"""apfjax command line from a checkout: the same as the ``apfjax`` console script
and ``python -m apfjax`` (see ``apfjax/cli.py``)."""

from apfjax.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
