# The study: does APF help? One point per configuration, in order of priority (when
# GPU time is short, the first points come first). Every point trains the agent
# without and with APF (train.apf: [false, true]) on common random numbers.
#
#   python run.py sweep configs/sweeps/study.yaml --points authors_kinematic --part K --out results/study
#   python run.py sweep configs/sweeps/study.yaml --points paper --out results/study
#   python run.py report results/study        # pools finished parts, rewrites the comparison
#
# parts: a point's seeds split into that many run directories, one jitted call each
# (sized so that one part fits one bounded GPU job); part K holds seed ids
# K*ceil(S/N) ... and the last part the rest. Change `parts` only before the point's
# first part has run: a sweep directory refuses another split of a point it holds.
# Sizes: the 40-run fp32 protocol took 276 s on one H100 (about 1.4 ms per loop step),
# and the update grows by about 0.37 ms per loop step per 20 more runs, so a part of
# 68-70 runs takes about 430-440 s + compile; a part must finish inside one bounded
# GPU job, since its checkpoints do not come back.
description: >-
  Analysis plan, fixed before any result of the study is seen. It was revised before
  any part ran, because an audit found that the two arms of a seed are paired (both
  agents start from the seed's key), that the authors' done rule errs in the APF arm
  alone, and that shaping started from an untrained potential.
  Primary endpoint: a seed fails when its success rate over its last 100 episodes
  (exploratory episodes, as trained) is below 50%. X and APF-X are paired by seed id,
  and the primary test is the exact McNemar test, two-sided, on the discordant seed
  pairs; Fisher's exact test, two-sided, and Boschloo's exact test stay beside it as
  secondary tests. Two co-primary hypotheses, with Holm's correction at a family-wise
  0.05: H1, authors_kinematic (the authors' code as published, whose done rule,
  shaped reward == 1, leaves APF-DDPG's goal transitions almost never terminal), and H2,
  authors_kinematic_clean (the same with done the environment's own terminal in both
  arms: the idea itself). The smaller of their two McNemar p-values is tested at
  0.025, the other at 0.05 only if the first is rejected. Every other point and test
  is exploratory. Secondary endpoint: the episodes until the 100-episode success rate
  first reaches 50%, right-censored at the end of training, compared with the
  log-rank test. The per-seed areas under the learning curve are compared with the
  paired bootstrap interval and the paired t-test of the per-seed differences. The
  seed counts follow from the pre-specified effect, the paper's failure rates (30%
  without APF, 10% with it): by exact enumeration with the arms failing
  independently, a lower bound since common keys can only raise it, McNemar's test
  has power 0.889 at 100 seeds per agent and α = 0.025 (each co-primary hypothesis's
  first Holm step; 0.929 at 0.05), against Fisher's 0.891 and 0.935, and 0.80 at 70
  seeds and 0.05 (0.19 at 20). In the paper's presets shaping starts once the
  potential has had one update; the authors' presets shape after more than 100.
  Reported beside the endpoints, not as endpoints - failures split into never
  learned and collapsed, the greedy success of the final policies (Wilson intervals
  over seeds), and the paper's per-episode t-test.
confirmatory:                    # the co-primary hypotheses: Holm's step-down over their McNemar p-values
  family_alpha: 0.05
  correction: holm
  hypotheses:
    - {point: authors_kinematic, states: "the authors' code as published (done = shaped reward == 1)"}
    - {point: authors_kinematic_clean, states: "the idea: the same with done = the env's own terminal in both arms"}
base: ../paper_authors_lr.yaml   # the one-factor points start from it
seed: 0
set:
  train.seeds: 20                # seeds per agent, unless a point says otherwise
points:
  # co-primary (H1): the authors' algorithm on the paper's task (kinematic, fixed goal),
  # their done rule included
  - {name: authors_kinematic, config: ../authors_code_kinematic_fixed.yaml, train.seeds: 100, parts: 3}
  # co-primary (H2): the same with done = the env's own terminal in both arms
  - {name: authors_kinematic_clean, config: ../authors_code_kinematic_fixed.yaml, agent.done_quirk: false,
     train.seeds: 100, parts: 3}
  # the paper's text with learning rates that learn
  - {name: paper_authors_lr, config: ../paper_authors_lr.yaml, train.seeds: 70, parts: 2}
  # the paper's text, its own learning rates
  - {name: paper, config: ../paper.yaml}
  # APF with other agents (each paper's settings on the paper's task)
  - {name: td3, config: ../td3.yaml}
  - {name: sac, config: ../sac.yaml}
  # One-factor points: paper_authors_lr with one of authors_kinematic's values, to
  # tell which design choice carries an effect. The learning rates are the authors'
  # already in the base; the task (kinematic stepping, fixed goal) is the paper's in
  # both; the queue and shaping settings are the same in both.
  - {name: factor_exploration, agent.exploration: gaussian, agent.noise_sigma: 0.1}
  - {name: factor_observation, env.observation: authors_code}        # (tip, goal, j1, j2, j4)
  - {name: factor_cell, apf.cell: 0.01}
  # (tip, goal) needs the goal in the observation: one factor from factor_observation
  - {name: factor_potential_state, env.observation: authors_code, apf.potential_state: tip_goal}
  - {name: factor_gamma_f, apf.gamma_f: 0.99}
  - {name: factor_warmup, apf.warmup_updates: 100, apf.warmup_rule: more_than}  # shaping after > 100 updates
  - {name: factor_split, apf.split: exact_relabel}
  - {name: factor_adam, agent.adam: keras, apf.adam: keras}
  - {name: factor_replay, agent.replay_sampling: without_replacement}
  - {name: factor_done_quirk, agent.done_quirk: true}
  - {name: factor_time_limit, env.time_limit_quirk: true}
  # Not a factor here: apf.min_trajectories: auto (authors_kinematic) starts at
  # good_batch / good_fraction = 32 / 0.5 = 64 entries, as the base's 64 does.
  # Not a factor here: env.collision_check matters only in dynamic stepping (authors_dynamic).
  #
  # last: the authors' code as published (dynamic stepping, a random goal per episode);
  # its cost per loop step is measured before it runs
  - {name: authors_dynamic, config: ../authors_code.yaml}
