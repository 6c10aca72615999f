description: APF warm-up, shaping from the first APF update (paper) vs after 100 updates (authors' code). Vmappable, one call.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.warmup_updates: [0, 100]
