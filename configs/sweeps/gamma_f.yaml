description: Shaping discount, gamma_F = 1 (paper text) vs 0.99 (authors' code). Vmappable, one call.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
grid:
  apf.gamma_f: [1.0, 0.99]
