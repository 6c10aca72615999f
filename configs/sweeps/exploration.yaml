description: Exploration, epsilon-greedy (epsilon 0.1, paper) vs Gaussian noise (sigma 0.1, authors' code). Static field, one call per point.
base: ../paper.yaml
seed: 0
set:
  # the paper text with the authors' learning rates: the paper's own (0.01 / 0.02)
  # do not learn in our runs (results/gpu_paper); every other field stays the paper's.
  agent.actor_lr: 0.001
  agent.critic_lr: 0.002
  apf.lr: 0.002
points:
  - {name: epsilon_greedy, agent.exploration: epsilon_greedy, agent.epsilon: 0.1}
  - {name: gaussian, agent.exploration: gaussian, agent.noise_sigma: 0.1}
