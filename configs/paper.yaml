# The paper's text (Chen, Schomaker & Cruz): deterministic kinematic Baxter, fixed goal,
# 6-D observation, ε-greedy DDPG, APF over 0.1 m tip cells with γ_F = 1.
preset: paper
env:
  name: baxter_reach
  step_mode: kinematic
  goal: fixed
  observation: paper          # (tip xyz, j1, j2, j4)
  collision: authors
  max_steps: 100
  time_limit_quirk: false
  collision_check: every_substep  # our choice (the paper's stepping is kinematic, where this is inert)
agent:
  algorithm: ddpg
  actor_hidden: [512, 512]
  critic_hidden: [512, 512]
  actor_lr: 0.01
  critic_lr: 0.02
  gamma: 0.99
  tau: 0.005
  batch_size: 64
  buffer_size: 10000
  exploration: epsilon_greedy
  epsilon: 0.1                # not given in the paper; our documented default
  noise_sigma: 0.1            # unused with epsilon_greedy
  done_quirk: false
  adam: optax                 # optax.adam: eps 1e-8 added to the bias-corrected sqrt(v)
  replay_sampling: with_replacement
apf:
  potential_state: tip
  cell: 0.1
  hidden: [512, 256]
  lr: 0.02
  gamma_f: 1.0
  warmup_updates: 0
  warmup_rule: at_least       # shaping once APF updates >= warmup_updates
  queue_capacity: 2000
  good_fraction: 0.5
  good_batch: 32
  bad_batch: 32
  min_trajectories: 64
  shaping: collection
  split: ties_good            # the top 50% plus any entry tied with the last good return
  adam: optax
train:
  apf: [false, true]          # APF off and on: the agents ddpg and apf_ddpg (agent.algorithm, with apf_ when on)
  seeds: 20
  seed: 0
  episodes: 2000
  chunk_episodes: 100
  compaction: []              # opt-in, e.g. [0.5, 0.25]: once <= 50% (then 25%) of the runs are live, step
                              # only those (not yet timed on a GPU; see the README)
  matmul_precision: tensorfloat32  # GPU only (the CPU computes fp32 either way); TensorFlow's
                                   # default on Ampere+, so what the authors' code would use there
report:
  smooth_window: 100
  last_window: 100
  failure_threshold: -20.0    # optimum is about -3; a stuck or colliding run is below -50
  ttest_on: raw
  bootstrap_samples: 2000
  ci: 0.95
  seed: 0
