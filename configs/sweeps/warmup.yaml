description: APF warm-up, shaping once Φ has had 1 update (the paper preset) vs 100 updates (authors' code). Vmappable, one call.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.warmup_updates: [1, 100]
