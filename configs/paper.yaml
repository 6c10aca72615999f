# The paper's text (Chen, Schomaker & Cruz): deterministic kinematic Baxter, fixed goal,
# 6-D observation, ε-greedy DDPG, APF over 0.1 m tip cells with γ_F = 1. Each value's
# comment names its source: the paper's text, the authors' code (where the paper is
# silent) or our choice (where both are silent or a value has no counterpart there).
preset: paper
env:
  name: baxter_reach          # our name for the paper's reaching task
  step_mode: kinematic        # paper's text: a deterministic environment (our reading: the joints are set)
  goal: fixed                 # paper's text: one goal area
  observation: paper          # paper's text: (tip xyz, j1, j2, j4)
  collision: authors          # the authors' scene: right arm against torso, pedestal and base
  max_steps: 100              # paper's text
  time_limit_quirk: false     # paper's text: 100 steps (the authors' code runs 101)
  collision_check: every_substep  # our choice (the paper's stepping is kinematic, where this is inert)
  action_scale: 0.19634954084936207  # paper's text: each joint changes by at most pi/16 rad per step
  substeps: 7                 # the authors' scene: 7 x 0.05 s = 0.35 s per RL step (dynamic stepping only)
  joint_speed_limit: 1.5      # the authors' scene: 1.5 rad/s for joints 1 to 4 (dynamic stepping only)
agent:
  algorithm: ddpg             # paper's text
  actor_hidden: [512, 512]    # paper's text
  critic_hidden: [512, 512]   # paper's text
  actor_lr: 0.01              # paper's text
  critic_lr: 0.02             # paper's text
  gamma: 0.99                 # paper's text
  tau: 0.005                  # authors' code (the paper gives none)
  batch_size: 64              # paper's text
  buffer_size: 10000          # paper's text
  exploration: epsilon_greedy # paper's text
  epsilon: 0.1                # our choice: the paper gives no ε
  noise_sigma: 0.1            # unused with epsilon_greedy (the authors' code's σ)
  done_quirk: false           # paper's text has no such rule (the authors' code: done = shaped reward == 1)
  adam: optax                 # our choice (the paper names no optimizer): optax.adam, eps 1e-8 on the bias-corrected sqrt(v)
  replay_sampling: with_replacement  # our choice (the paper does not say)
apf:
  potential_state: tip        # paper's text
  cell: 0.1                   # paper's text
  hidden: [512, 256]          # paper's text
  lr: 0.02                    # paper's text
  gamma_f: 1.0                # paper's text: F = Φ(Z(s')) − Φ(Z(s))
  warmup_updates: 1           # our choice (the paper is silent on when shaping starts; it names no warm-up):
                              # shaping starts once Φ has had one update, never from the untrained Φ
  warmup_rule: at_least       # our choice: shaping once APF updates >= warmup_updates, i.e. from the episode
                              # after the first APF update
  queue_capacity: 2000        # paper's text
  good_fraction: 0.5          # paper's text
  good_batch: 32              # paper's text: half of the batch of 64
  bad_batch: 32               # paper's text: half of the batch of 64
  min_trajectories: 64        # our choice (the paper does not say): one batch; equal to auto at 32 / 0.5
  shaping: collection         # paper's text: the shaped reward is stored
  split: top_fraction         # paper's text: the first 50% by return are good, exactly floor(count / 2)
  adam: optax                 # our choice, as agent.adam
train:
  apf: [false, true]          # paper's text: DDPG and APF-DDPG (the agents ddpg and apf_ddpg)
  seeds: 20                   # paper's text
  seed: 0                     # our choice
  episodes: 2000              # paper's text
  chunk_episodes: 100         # our choice: episodes per jitted call and per checkpoint
  keep_checkpoints: 2         # our choice: the newest two checkpoints stay on disk (more: policies mid-training)
  compaction: []              # our choice: opt-in, e.g. [0.5, 0.25]: once <= 50% (then 25%) of the runs are live,
                              # step only those (not yet timed on a GPU; see the README)
  adam_layout: leaves         # our choice: Adam and the Polyak update leaf by leaf; flat (one vector per network)
                              # computes the same formulas up to last-bit rounding; its GPU speed is not yet measured
  matmul_precision: highest   # paper's text: an Nvidia 2080 Ti, which has no tf32, so full fp32. GPU only (the CPU
                              # computes fp32 either way); tensorfloat32 is faster on Ampere and later GPUs
report:
  smooth_window: 100          # paper's text: curves smoothed over 100 episodes
  last_window: 100            # paper's text: the last 100 episodes
  failure_threshold: -20.0    # our choice: optimum is about -3; a stuck or colliding run is below -50
  primary_endpoint: failure_success   # our choice, fixed before the study: failures by last-100 success rate
  success_threshold: 0.5      # our choice: a seed that succeeds in under half its last 100 episodes fails
  primary_test: mcnemar       # our choice, fixed before the study: exact McNemar on the seed pairs (both agents
                              # of a seed share its key); Fisher's and Boschloo's tests beside it
  ttest_on: raw               # our choice
  bootstrap_samples: 2000     # our choice
  ci: 0.95                    # our choice
  seed: 0                     # our choice
  auc_episodes: 500           # our choice: the early area under the learning curve, episodes 0-499
  alpha: 0.05                 # our choice
  power: 0.8                  # our choice
