preset: authors_code_kinematic_fixed
env:
  name: baxter_reach
  step_mode: kinematic
  goal: fixed
  observation: authors_code
  collision: authors
  max_steps: 100
  time_limit_quirk: true
  collision_check: final_pose
  action_scale: 0.19634954084936207
  substeps: 7
  joint_speed_limit: 1.5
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
  exploration: gaussian
  epsilon: 0.1
  noise_sigma: 0.1
  done_quirk: false
  adam: keras
  replay_sampling: without_replacement
ddpg: {}
apf:
  potential_state: tip_goal
  cell: 0.01
  hidden:
  - 512
  - 256
  lr: 0.002
  gamma_f: 0.99
  warmup_updates: 100
  warmup_rule: more_than
  queue_capacity: 2000
  good_fraction: 0.5
  good_batch: 32
  bad_batch: 32
  min_trajectories: auto
  shaping: collection
  split: exact_relabel
  adam: keras
train:
  apf:
  - false
  - true
  seeds: 34
  seed: 0
  episodes: 2000
  chunk_episodes: 100
  keep_checkpoints: 2
  compaction: []
  adam_layout: leaves
  matmul_precision: highest
report:
  smooth_window: 100
  last_window: 100
  failure_threshold: -20.0
  ttest_on: raw
  bootstrap_samples: 2000
  ci: 0.95
  seed: 0
  auc_episodes: 500
  alpha: 0.05
  power: 0.8
  primary_endpoint: failure_success
  success_threshold: 0.5
  primary_test: mcnemar
