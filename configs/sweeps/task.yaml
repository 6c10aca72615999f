description: Task definition, fixed goal with the 6-D observation (paper) vs a random goal per episode with the 9-D observation (authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
points:
  - {name: fixed_goal, env.goal: fixed, env.observation: paper}
  - {name: random_goal, env.goal: box, env.observation: authors_code}
