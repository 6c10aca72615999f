"""The jitted core's building blocks, pure functions on pytrees that know nothing of the
config file or the host: networks, the optimiser, the replay buffer, the trajectory
queue, APF (potential, targets, update, shaping) and compaction of live runs (its
schedule's sizes and work count in plain numpy: ``schedule``). They take the values
they need: a section's fields, numbers, never the whole config."""
