description: APF warm-up, shaping from the first APF update (paper) vs after 100 updates (authors' code). Vmappable, one call.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
grid:
  apf.warmup_updates: [0, 100]
