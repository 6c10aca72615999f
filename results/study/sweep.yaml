description: "Analysis plan, fixed before any result of the study is seen. It was\
  \ revised before any part ran, because an audit found that the two arms of a seed\
  \ are paired (both agents start from the seed's key), that the authors' done rule\
  \ errs in the APF arm alone, and that shaping started from an untrained potential.\
  \ Primary endpoint: a seed fails when its success rate over its last 100 episodes\
  \ (exploratory episodes, as trained) is below 50%. X and APF-X are paired by seed\
  \ id, and the primary test is the exact McNemar test, two-sided, on the discordant\
  \ seed pairs; Fisher's exact test, two-sided, and Boschloo's exact test stay beside\
  \ it as secondary tests. Two co-primary hypotheses, with Holm's correction at a\
  \ family-wise 0.05: H1, authors_kinematic (the authors' code as published, whose\
  \ done rule, shaped reward == 1, leaves APF-DDPG's goal transitions almost never\
  \ terminal), and H2, authors_kinematic_clean (the same with done the environment's\
  \ own terminal in both arms: the idea itself). The smaller of their two McNemar\
  \ p-values is tested at 0.025, the other at 0.05 only if the first is rejected.\
  \ Every other point and test is exploratory. Secondary endpoint: the episodes until\
  \ the 100-episode success rate first reaches 50%, right-censored at the end of training,\
  \ compared with the log-rank test. The per-seed areas under the learning curve are\
  \ compared with the paired bootstrap interval and the paired t-test of the per-seed\
  \ differences. The seed counts follow from the pre-specified effect, the paper's\
  \ failure rates (30% without APF, 10% with it): by exact enumeration with the arms\
  \ failing independently, a lower bound since common keys can only raise it, McNemar's\
  \ test has power 0.889 at 100 seeds per agent and \u03B1 = 0.025 (each co-primary\
  \ hypothesis's first Holm step; 0.929 at 0.05), against Fisher's 0.891 and 0.935,\
  \ and 0.80 at 70 seeds and 0.05 (0.19 at 20). In the paper's presets shaping starts\
  \ once the potential has had one update; the authors' presets shape after more than\
  \ 100. Reported beside the endpoints, not as endpoints - failures split into never\
  \ learned and collapsed, the greedy success of the final policies (Wilson intervals\
  \ over seeds), and the paper's per-episode t-test."
confirmatory:
  family_alpha: 0.05
  correction: holm
  hypotheses:
  - point: authors_kinematic
    states: the authors' code as published (done = shaped reward == 1)
  - point: authors_kinematic_clean
    states: 'the idea: the same with done = the env''s own terminal in both arms'
base:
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
    exploration: epsilon_greedy
    epsilon: 0.1
    noise_sigma: 0.1
    done_quirk: false
    adam: optax
    replay_sampling: with_replacement
  ddpg: {}
  apf:
    potential_state: tip
    cell: 0.1
    hidden:
    - 512
    - 256
    lr: 0.002
    gamma_f: 1.0
    warmup_updates: 1
    warmup_rule: at_least
    queue_capacity: 2000
    good_fraction: 0.5
    good_batch: 32
    bad_batch: 32
    min_trajectories: 64
    shaping: collection
    split: top_fraction
    adam: optax
  train:
    apf:
    - false
    - true
    seeds: 20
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
seed: 0
set:
  train.seeds: 20
points:
- name: authors_kinematic
  config:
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
      done_quirk: true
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
      seeds: 20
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
  train.seeds: 100
  parts: 3
- name: authors_kinematic_clean
  config:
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
      done_quirk: true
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
      seeds: 20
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
  agent.done_quirk: false
  train.seeds: 100
  parts: 3
- name: paper_authors_lr
  config:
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
      exploration: epsilon_greedy
      epsilon: 0.1
      noise_sigma: 0.1
      done_quirk: false
      adam: optax
      replay_sampling: with_replacement
    ddpg: {}
    apf:
      potential_state: tip
      cell: 0.1
      hidden:
      - 512
      - 256
      lr: 0.002
      gamma_f: 1.0
      warmup_updates: 1
      warmup_rule: at_least
      queue_capacity: 2000
      good_fraction: 0.5
      good_batch: 32
      bad_batch: 32
      min_trajectories: 64
      shaping: collection
      split: top_fraction
      adam: optax
    train:
      apf:
      - false
      - true
      seeds: 20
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
  train.seeds: 70
  parts: 2
- name: paper
  config:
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
      actor_lr: 0.01
      critic_lr: 0.02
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
    ddpg: {}
    apf:
      potential_state: tip
      cell: 0.1
      hidden:
      - 512
      - 256
      lr: 0.02
      gamma_f: 1.0
      warmup_updates: 1
      warmup_rule: at_least
      queue_capacity: 2000
      good_fraction: 0.5
      good_batch: 32
      bad_batch: 32
      min_trajectories: 64
      shaping: collection
      split: top_fraction
      adam: optax
    train:
      apf:
      - false
      - true
      seeds: 20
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
- name: td3
  config:
    preset: td3
    env:
      name: baxter_reach
      step_mode: kinematic
      goal: fixed
      observation: paper
      collision: authors
      max_steps: 100
      time_limit_quirk: false
      collision_check: every_substep
      action_scale: 0.19634954084936207
      substeps: 7
      joint_speed_limit: 1.5
    agent:
      algorithm: td3
      actor_hidden:
      - 400
      - 300
      critic_hidden:
      - 400
      - 300
      actor_lr: 0.001
      critic_lr: 0.001
      gamma: 0.99
      tau: 0.005
      batch_size: 100
      buffer_size: 200000
      exploration: gaussian
      epsilon: 0.1
      noise_sigma: 0.1
      done_quirk: false
      adam: optax
      replay_sampling: with_replacement
    td3:
      target_noise: 0.2
      noise_clip: 0.5
      policy_delay: 2
    apf:
      potential_state: tip
      cell: 0.1
      hidden:
      - 512
      - 256
      lr: 0.02
      gamma_f: 1.0
      warmup_updates: 1
      warmup_rule: at_least
      queue_capacity: 2000
      good_fraction: 0.5
      good_batch: 32
      bad_batch: 32
      min_trajectories: 64
      shaping: collection
      split: top_fraction
      adam: optax
    train:
      apf:
      - false
      - true
      seeds: 20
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
- name: sac
  config:
    preset: sac
    env:
      name: baxter_reach
      step_mode: kinematic
      goal: fixed
      observation: paper
      collision: authors
      max_steps: 100
      time_limit_quirk: false
      collision_check: every_substep
      action_scale: 0.19634954084936207
      substeps: 7
      joint_speed_limit: 1.5
    agent:
      algorithm: sac
      actor_hidden:
      - 256
      - 256
      critic_hidden:
      - 256
      - 256
      actor_lr: 0.0003
      critic_lr: 0.0003
      gamma: 0.99
      tau: 0.005
      batch_size: 256
      buffer_size: 200000
      exploration: epsilon_greedy
      epsilon: 0.1
      noise_sigma: 0.1
      done_quirk: false
      adam: optax
      replay_sampling: with_replacement
    sac:
      init_temperature: 1.0
      temperature_lr: 0.0003
      target_entropy: -1.0
      log_std_min: -20.0
      log_std_max: 2.0
    apf:
      potential_state: tip
      cell: 0.1
      hidden:
      - 512
      - 256
      lr: 0.02
      gamma_f: 1.0
      warmup_updates: 1
      warmup_rule: at_least
      queue_capacity: 2000
      good_fraction: 0.5
      good_batch: 32
      bad_batch: 32
      min_trajectories: 64
      shaping: collection
      split: top_fraction
      adam: optax
    train:
      apf:
      - false
      - true
      seeds: 20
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
- name: factor_exploration
  agent.exploration: gaussian
  agent.noise_sigma: 0.1
- name: factor_observation
  env.observation: authors_code
- name: factor_cell
  apf.cell: 0.01
- name: factor_potential_state
  env.observation: authors_code
  apf.potential_state: tip_goal
- name: factor_gamma_f
  apf.gamma_f: 0.99
- name: factor_warmup
  apf.warmup_updates: 100
  apf.warmup_rule: more_than
- name: factor_split
  apf.split: exact_relabel
- name: factor_adam
  agent.adam: keras
  apf.adam: keras
- name: factor_replay
  agent.replay_sampling: without_replacement
- name: factor_done_quirk
  agent.done_quirk: true
- name: factor_time_limit
  env.time_limit_quirk: true
- name: authors_dynamic
  config:
    preset: authors_code
    env:
      name: baxter_reach
      step_mode: dynamic
      goal: box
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
      done_quirk: true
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
      seeds: 20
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
