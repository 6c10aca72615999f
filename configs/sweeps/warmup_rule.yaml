description: Warm-up boundary with 100 warm-up updates, shaping once APF updates >= 100 vs > 100 (authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
set:
  apf.warmup_updates: 100     # the rule only matters with a warm-up; 100 as in the authors' code
grid:
  apf.warmup_rule: [at_least, more_than]
