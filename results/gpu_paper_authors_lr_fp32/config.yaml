preset: paper
env:
  name: baxter_reach
  step_mode: kinematic
  goal: fixed
  observation: paper
  collision: authors
  max_steps: 100
  time_limit_quirk: false
  collision_check: every_substep
agent:
  algorithm: ddpg
  actor_hidden:
  - 512
  - 512
  critic_hidden:
  - 512
  - 512
  actor_lr: 0.001
  critic_lr: 0.002
  gamma: 0.99
  tau: 0.005
  batch_size: 64
  buffer_size: 10000
  exploration: epsilon_greedy
  epsilon: 0.1
  noise_sigma: 0.1
  done_quirk: false
  adam: optax
  replay_sampling: with_replacement
apf:
  potential_state: tip
  cell: 0.1
  hidden:
  - 512
  - 256
  lr: 0.002
  gamma_f: 1.0
  warmup_updates: 0
  queue_capacity: 2000
  good_fraction: 0.5
  good_batch: 32
  bad_batch: 32
  min_trajectories: 64
  shaping: collection
  warmup_rule: at_least
  split: ties_good
  adam: optax
train:
  agents:
  - ddpg
  - apf_ddpg
  seeds: 20
  seed: 0
  episodes: 2000
  chunk_episodes: 100
  matmul_precision: highest
  compaction: []
report:
  smooth_window: 100
  last_window: 100
  failure_threshold: -20.0
  ttest_on: raw
  bootstrap_samples: 2000
  ci: 0.95
  seed: 0
