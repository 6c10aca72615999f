"""The host side: the loop that drives the jitted chunks (``runner``), the checks made
of a run directory before writing (``rundir``; its files are ``apfjax.run_files``),
checkpoints, provenance, sweeps (``sweep_file``: the file's points; ``sweep``: running
them), pooling of seed parts and the comparison across a sweep's points."""
