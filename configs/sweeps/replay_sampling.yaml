description: Replay batches drawn with replacement vs without (a uniform subset, authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  agent.replay_sampling: [with_replacement, without_replacement]
