"""The jitted core's building blocks, pure functions on pytrees that know nothing of the
config file or the host: networks, the optimiser, the replay buffer, the trajectory
queue, APF (potential, targets, update, shaping) and compaction of live runs."""
