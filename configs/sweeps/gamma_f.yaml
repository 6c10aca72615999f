description: Shaping discount, gamma_F = 1 (paper text) vs 0.99 (authors' code). Vmappable, one call.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.gamma_f: [1.0, 0.99]
