# SAC with automatic temperature (Haarnoja et al., 2018, "Soft Actor-Critic
# Algorithms and Applications") without and with APF on the paper's task
# (configs/paper.yaml: kinematic Baxter, fixed goal, APF over 0.1 m tip cells).
# From the SAC paper: Adam with learning rate 3e-4 for the actor, both critics and
# the temperature, batch 256, τ = 0.005 (target update every step), γ = 0.99,
# networks of 256 and 256 ReLU units, target entropy −|A| (= −3 here), α = 1 at the
# start (as in the authors' code); the log σ clip [-20, 2] is the authors' code's.
# Adapted to this task:
# - replay buffer 200,000: every step of the 2000-episode, 100-step protocol, as the
#   paper's 10^6 holds every step of its 10^6-step runs;
# - no opening phase of uniform random actions: learning starts once the buffer
#   holds one batch, as for DDPG here, so the comparisons differ in the algorithm only.
# SAC explores by sampling its policy: agent.exploration, epsilon and noise_sigma
# are not used.
extends: paper.yaml
preset: sac
agent:
  algorithm: sac
  actor_hidden: [256, 256]
  critic_hidden: [256, 256]
  actor_lr: 0.0003
  critic_lr: 0.0003
  gamma: 0.99
  tau: 0.005
  batch_size: 256
  buffer_size: 200000
sac:
  init_temperature: 1.0
  temperature_lr: 0.0003
  target_entropy: -1.0        # per action dimension: H̄ = −1 × |A|
  log_std_min: -20.0
  log_std_max: 2.0
