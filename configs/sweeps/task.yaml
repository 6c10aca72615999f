description: Task definition, fixed goal with the 6-D observation (paper) vs a random goal per episode with the 9-D observation (authors' code). Static, one call per point.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
points:
  - {name: fixed_goal, env.goal: fixed, env.observation: paper}
  - {name: random_goal, env.goal: box, env.observation: authors_code}
