# The high-level phase's tiny config: 2 envs, a small network, a few updates. The step-level env
# tests and the high-level CLI run share it.
phase: high_level
seed: 0
env:
  num_envs: 2
sim:
  contacts: full
  joint_noise: 0.02
steps:
  max_actions: 3
  explorer: annealing
agent:
  hidden: [16, 16]
  learning_rate: 0.01
  optimizer: adam
  acting_refresh: 2
train:
  total_updates: 4
  iterations_per_chunk: 1
  updates_per_iteration: 2
  minibatch: 4
  replay_capacity: 32
  min_replay: 2
  checkpoint_every: 1
  keep_checkpoints: 2
  episodes_per_chunk: 8
