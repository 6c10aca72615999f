description: Trajectory queue, capacity 500 vs 2000 and good fraction 25% vs 50%. Capacity is static, the fraction vmappable - 2 calls of 2 points.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  apf.queue_capacity: [500, 2000]
  apf.good_fraction: [0.25, 0.5]
