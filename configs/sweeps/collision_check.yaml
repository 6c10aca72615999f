description: Collision timing in dynamic stepping, contacts checked on every physics substep's pose vs only on the pose after the 7 substeps (authors' code). Starts from paper_authors_lr with env.step_mode dynamic, because kinematic stepping has one pose per step and ignores the switch. Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
set:
  env.step_mode: dynamic
grid:
  env.collision_check: [every_substep, final_pose]
