description: Trajectory queue, capacity 500 vs 2000 and good fraction 25% vs 50%, updates starting at good_batch / good_fraction entries (64 or 128, the authors' rule), so that every point's first update draws a full good batch. Capacity is static, the fraction vmappable (and with it the start) - 2 calls of 2 points.
base: ../paper_authors_lr.yaml
seed: 0
set: {apf.min_trajectories: auto}
grid:
  apf.queue_capacity: [500, 2000]
  apf.good_fraction: [0.25, 0.5]
