description: Potential-state definition, 0.1 m vs 0.01 m cells, tip only vs tip and goal. The goal-in-Z points need the goal in the observation, so every point uses observation authors_code (fixed goal).
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
  env.observation: authors_code
grid:
  apf.cell: [0.1, 0.01]
  apf.potential_state: [tip, tip_goal]
