# The one tiny config every test shares: 4 envs, 0.5 s chunks (100 physics steps at dt = 5 ms).
# tests/conftest.py compiles the same rollout shapes, so the CLI subprocess test loads it from the
# persistent compilation cache instead of compiling again.
phase: low_level
seed: 0
env:
  num_envs: 4
sim:
  contacts: full
  joint_noise: 0.02
demo:
  seconds: 1.0
  report_every_s: 0.5
