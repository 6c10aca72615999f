description: Adam for actor, critic and APF, optax's (eps 1e-8 after the bias correction) vs Keras's (eps 1e-7 before it, authors' code). Static, one call per point.
base: ../paper_authors_lr.yaml
seed: 0
points:
  - {name: optax, agent.adam: optax, apf.adam: optax}
  - {name: keras, agent.adam: keras, apf.adam: keras}
