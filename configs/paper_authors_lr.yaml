# The paper's text with the authors' learning rates (actor 0.001, critic and APF 0.002):
# the paper's own (0.01 / 0.02) do not learn in our runs (results/gpu_paper). Every
# other field stays the paper's, and so does the preset name, so that its runs' configs
# equal those of `paper.yaml --set` with these rates. The sweeps' base.
extends: paper.yaml
agent:
  actor_lr: 0.001
  critic_lr: 0.002
apf:
  lr: 0.002
