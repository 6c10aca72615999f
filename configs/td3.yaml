# TD3 (Fujimoto, van Hoof & Meger, 2018) without and with APF on the paper's task
# (configs/paper.yaml: kinematic Baxter, fixed goal, APF over 0.1 m tip cells).
# From the TD3 paper: Adam with learning rate 1e-3 for the actor and both critics,
# batch 100, τ = 0.005, γ = 0.99, Gaussian exploration N(0, 0.1²), target-policy
# noise 0.2 clipped to ±0.5, one actor and target update per 2 critic updates,
# networks of 400 and 300 ReLU units.
# Adapted to this task:
# - replay buffer 200,000: every step of the 2000-episode, 100-step protocol, as the
#   paper's 10^6 holds every step of its 10^6-step runs;
# - no opening phase of uniform random actions (the paper's first 1,000 or 10,000
#   steps): learning starts once the buffer holds one batch, as for DDPG here, so
#   the comparisons differ in the algorithm only.
extends: paper.yaml
preset: td3
agent:
  algorithm: td3
  actor_hidden: [400, 300]
  critic_hidden: [400, 300]
  actor_lr: 0.001
  critic_lr: 0.001
  gamma: 0.99
  tau: 0.005
  batch_size: 100
  buffer_size: 200000
  exploration: gaussian
  noise_sigma: 0.1
td3:
  target_noise: 0.2
  noise_clip: 0.5
  policy_delay: 2
