# The README's cluster figure (On a cluster): one point of 8 parts, each part the smoke
# run's size (2 seeds per agent x 20 episodes), trained serially or as Ray tasks.
base: ../configs/smoke.yaml
seed: 0
points:
  - {name: smoke, train.seeds: 16, parts: 8}
