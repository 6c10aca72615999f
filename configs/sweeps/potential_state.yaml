description: Potential-state definition, 0.1 m vs 0.01 m cells, tip only vs tip and goal. The goal-in-Z points need the goal in the observation, so every point uses observation authors_code (fixed goal).
base: ../paper_authors_lr.yaml
seed: 0
set:
  env.observation: authors_code
grid:
  apf.cell: [0.1, 0.01]
  apf.potential_state: [tip, tip_goal]
