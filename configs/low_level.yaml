# The paper's low-level phase (Sec. 3.6): per-joint commands for the 15 walking joints at 2 Hz.
# Until the trainer lands, `python -m mjxwalk.train` runs the standing demo with these settings.
phase: low_level
seed: 0
env:
  num_envs: 256        # episodes stepped in parallel; raise it on a GPU (throughput needs large batches)
sim:
  contacts: full       # full | feet | none
  joint_noise: 0.02    # rad, start-pose jitter
demo:
  seconds: 10.0        # simulated time of the standing demo
  report_every_s: 2.0
