description: Stepping, kinematic (paper, deterministic) vs 7 physics substeps (authors' CoppeliaSim scene). Dynamic mode is about 30x slower per step on a GPU.
base: ../paper_authors_lr.yaml
seed: 0
grid:
  env.step_mode: [kinematic, dynamic]
