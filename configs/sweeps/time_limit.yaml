description: The authors' time limit, 101 steps with -1 on the last, vs 100 steps. Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  env.time_limit_quirk: [false, true]
