# The paper's text with the authors' learning rates (actor 0.001, critic and APF 0.002):
# the paper's own (0.01 / 0.02) did not learn in our runs on the earlier collision model
# (results/gpu_paper). Every other field stays paper.yaml's (the paper's text or our
# choice, as commented there), and so does the preset name, so that its runs' configs
# equal those of `paper.yaml --set` with these rates. The sweeps' base.
extends: paper.yaml
agent:
  actor_lr: 0.001             # authors' code
  critic_lr: 0.002            # authors' code
apf:
  lr: 0.002                   # authors' code
