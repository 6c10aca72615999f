# The authors' algorithm on the paper's task: everything of authors_code.yaml (their
# learning rates, exploration, quirks, Adam, replay, queue split, warm-up, the 9-value
# observation and the (tip, goal) potential state over 0.01 m cells), but kinematic
# stepping and the paper's fixed goal. Its collision_check (final_pose) is inert under
# kinematic stepping.
extends: authors_code.yaml
preset: authors_code_kinematic_fixed
env:
  step_mode: kinematic
  goal: fixed
