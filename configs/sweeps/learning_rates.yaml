description: Learning rates, paper text (actor 0.01, critic and APF 0.02) vs the authors' code (10x smaller). Vmappable, one jitted call.
base: ../paper.yaml
seed: 0
points:
  - {name: paper_lr, agent.actor_lr: 0.01, agent.critic_lr: 0.02, apf.lr: 0.02}
  - {name: authors_lr, agent.actor_lr: 0.001, agent.critic_lr: 0.002, apf.lr: 0.002}
