# A CPU smoke test of the whole pipeline: 2 seeds x 20 episodes with small networks
# and a small queue, so APF starts updating after 8 episodes. Well under a minute on
# a 2-core laptop, compile included.
extends: paper.yaml
preset: smoke
env:
  max_steps: 30
agent:
  actor_hidden: [32, 32]
  critic_hidden: [32, 32]
  batch_size: 16
  buffer_size: 1000
apf:
  hidden: [32, 16]
  queue_capacity: 16
  good_batch: 4
  bad_batch: 4
  min_trajectories: 8
train:
  seeds: 2
  episodes: 20
  chunk_episodes: 10
report:
  smooth_window: 5
  last_window: 5
