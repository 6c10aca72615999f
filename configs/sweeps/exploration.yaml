description: Exploration, epsilon-greedy (epsilon 0.1, paper) vs Gaussian noise (sigma 0.1, authors' code). Static field, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
points:
  - {name: epsilon_greedy, agent.exploration: epsilon_greedy, agent.epsilon: 0.1}
  - {name: gaussian, agent.exploration: gaussian, agent.noise_sigma: 0.1}
