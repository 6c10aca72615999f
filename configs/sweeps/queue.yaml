description: Trajectory queue, capacity 500 vs 2000 and good fraction 25% vs 50%. Capacity is static, the fraction vmappable - 2 calls of 2 points.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
grid:
  apf.queue_capacity: [500, 2000]
  apf.good_fraction: [0.25, 0.5]
