# The one tiny config every test shares: 4 envs, a small network and a few updates per chunk.
# tests/conftest.py builds the env of this config, so the CLI subprocess tests load its compiled
# programs from the persistent compilation cache where they can.
phase: low_level
seed: 0
env:
  num_envs: 4
sim:
  contacts: full
  joint_noise: 0.02
agent:
  hidden: [32, 32]
  learning_rate: 0.01
  acting_refresh: 2
train:
  total_updates: 8
  iterations_per_chunk: 2
  updates_per_iteration: 2
  minibatch: 8
  replay_capacity: 64
  min_replay: 4
  checkpoint_every: 1
  keep_checkpoints: 2
  episodes_per_chunk: 16
