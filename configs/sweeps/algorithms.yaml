description: DDPG, TD3 and SAC, each without and with APF, on the paper's task with the paper's shared agent settings (networks, learning rates, batch, buffer), so that only the algorithm differs; one jitted call per algorithm. configs/td3.yaml and configs/sac.yaml hold each algorithm's own papers' settings instead.
base: ../paper.yaml
seed: 0
grid:
  agent.algorithm: [ddpg, td3, sac]
