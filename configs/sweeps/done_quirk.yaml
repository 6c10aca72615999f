description: The authors' done flag, terminal = (shaped reward == 1), vs terminal = success or collision. Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  agent.done_quirk: [false, true]
