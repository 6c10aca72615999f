description: Stepping, kinematic (paper, deterministic) vs 7 physics substeps (authors' CoppeliaSim scene). Dynamic mode is about 30x slower per step on a GPU.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
grid:
  env.step_mode: [kinematic, dynamic]
