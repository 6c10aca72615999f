# The study: does APF help? One point per configuration, in order of priority (when
# device time is short, the first points come first). Every point trains the agent
# without and with APF (train.apf: [false, true]) on common random numbers.
#
#   python run.py sweep configs/sweeps/study.yaml --points authors_kinematic --part K --out results/study
#   python run.py sweep configs/sweeps/study.yaml --points paper --out results/study
#   python run.py report results/study        # pools finished parts, rewrites the comparison
#
# parts: a point's seeds split into that many run directories, one jitted call each
# (sized so that one part fits one bounded device call); part K holds seed ids
# K*ceil(S/N) ... and the last part the rest. Change `parts` only before the point's
# first part has run: a sweep directory refuses another split of a point it holds.
# Sizes: the 40-run fp32 protocol took 276 s on one H100 (about 1.4 ms per loop step),
# and the update grows by about 0.37 ms per loop step per 20 more runs, so a part of
# 68-70 runs takes about 430-440 s + compile; a part must finish inside one device
# call, since its checkpoints do not come back.
description: >-
  Analysis plan, fixed before any result of the study is seen.
  Primary endpoint: a seed fails when its success rate over its last 100 episodes
  (exploratory episodes, as trained) is below 50%; the failure counts of X and APF-X
  are compared with Fisher's exact test, two-sided, and with Boschloo's exact test as
  a second exact test. Secondary endpoint: the episodes until the 100-episode success
  rate first reaches 50%, right-censored at the end of training, compared with the
  log-rank test. Significance level 0.05. The seed counts follow from the
  pre-specified effect, the paper's failure rates (30% without APF, 10% with it):
  Fisher's exact test has power 0.93 at 100 seeds per agent and 0.81 at 70 (0.24 at
  20). Only the primary test of authors_kinematic is confirmatory; every other test
  and point is exploratory. Reported beside them, not as endpoints - failures split
  into never learned and collapsed, the greedy success of the final policies, and the
  paper's per-episode t-test.
base: ../paper_authors_lr.yaml   # the one-factor points start from it
seed: 0
set:
  train.seeds: 20                # seeds per agent, unless a point says otherwise
points:
  # confirmatory: the authors' algorithm on the paper's task (kinematic, fixed goal)
  - {name: authors_kinematic, config: ../authors_code_kinematic_fixed.yaml, train.seeds: 100, parts: 3}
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
