# The authors' published code (TensorFlow + CoppeliaSim), as read from it: physics
# stepping, a random goal per episode that is part of the observation, Gaussian
# exploration, 10x smaller learning rates, APF over 0.01 m cells of (tip, goal),
# γ_F = 0.99 with shaping after more than 100 APF updates, Keras's Adam, replay batches
# without repeats, their trajectory heap (exactly the top half good, their skip rule,
# updates from good_batch / good_fraction entries on), and both of the code's quirks.
# Every value below follows the authors' code; every other one is paper.yaml's (the
# paper's text or our choice, as commented there), among them full fp32 matmuls as on
# the paper's 2080 Ti.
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
  min_trajectories: auto      # updates start at good_batch / good_fraction = 64 entries
  split: exact_relabel        # their heapq queue: exactly the top floor(count / 2) good, a drawn bad entry tied
                              # with the last good return relabelled good, no update while the best return
                              # equals that of the last bad entry of the heap array
  adam: keras
