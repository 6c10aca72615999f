"""The host side: the loop that drives the jitted chunks (``runner``), run directories
and their checks (``rundir``), checkpoints, provenance, sweeps, pooling of seed parts
and the comparison across a sweep's points."""
