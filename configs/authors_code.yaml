# The authors' published code (TensorFlow + CoppeliaSim), as read from it: physics
# stepping, a random goal per episode that is part of the observation, Gaussian
# exploration, 10x smaller learning rates, APF over 0.01 m cells of (tip, goal),
# γ_F = 0.99 with shaping after more than 100 APF updates, Keras's Adam, replay batches
# without repeats, exactly the top half of the queue as good, and both of the code's quirks.
extends: paper.yaml
preset: authors_code
env:
  step_mode: dynamic
  goal: box
  observation: authors_code   # (tip xyz, goal xyz, j1, j2, j4)
  time_limit_quirk: true      # 101 steps, -1 on the last
  collision_check: final_pose # one check, on the pose after the 7 substeps
agent:
  actor_lr: 0.001
  critic_lr: 0.002
  exploration: gaussian
  noise_sigma: 0.1
  done_quirk: true            # terminal = (shaped reward == 1)
  adam: keras                 # eps 1e-7 added to sqrt(v) before the bias correction
  replay_sampling: without_replacement
apf:
  potential_state: tip_goal
  cell: 0.01
  lr: 0.002
  gamma_f: 0.99
  warmup_updates: 100
  warmup_rule: more_than      # shaping once APF updates > 100
  split: exact_relabel        # exactly the top half is good; a drawn bad entry tied with it is relabelled good
  adam: keras
