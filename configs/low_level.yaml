# The paper's low-level phase (Sec. 3.6): per-joint commands for the 15 walking joints at 2 Hz,
# trained by Q-learning with the greedy per-joint builder. A value with a section number is the
# paper's; "ours" marks every value the paper does not give (docs/paper-map.md, "Departures").
# Ours too, though not keys: the state's fixed per-entry scale and its clip at +-5 before the
# network (mjxwalk.env.observe.OBS_CLIP), which kept plain SGD from diverging.
phase: low_level
seed: 0                     # ours
env:
  num_envs: auto            # ours: 16 on a CPU, 4096 on a GPU (the paper ran one simulation)
  control_hz: 2.0           # Sec. 3.6.5: a new action every 0.5 s
  step_fraction: 0.05       # Sec. 3.6.1: +-5% of the joint's range
  command_base: measured    # Sec. 3.6.5: the change applies to the measured angle
  keep_target: hold         # ours: a kept joint holds its target (RESULTS.md, section 4)
  history: 10               # Sec. 3.6.2: the last 10 actions
  episode_seconds: 600.0    # Sec. 3.6.6: the 10-minute episode
  goal_square: 20.0         # Sec. 4.2: goals on a 20 m square around the start
  goal_min_distance: 1.0    # ours
  goal_radius: 0.5          # ours
  fall_pelvis_z: 0.6        # ours: pelvis below 0.6 m (standing: 0.93 m)
  fall_tilt_deg: 60.0       # ours: torso tilted more than 60 degrees
  contact_height: 0.005     # ours: a sole corner this close to the floor touches it
  contact_force: 1.0        # ours: N under a foot for its contact flag
reward:                     # Sec. 3.6.6, Eq. 10-16; ours: each term clipped to its range, max 150
  time_start: 60.0          # Eq. 10
  time_rate: 0.1            # Eq. 10
  distance: 15.0            # Eq. 11
  angle: 15.0               # Eq. 12
  gradual: 15.0             # Eq. 13
  stability: 15.0           # Eq. 14
  joint_angle: 15.0         # Eq. 15
  joint_torque: 15.0        # Eq. 16
  angle_margin: 0.1         # ours: Eq. 15 thresholds 10% of the range in from each limit
  torque_margin: 0.2        # ours: Eq. 16 thresholds at 80% of the effort limit
  scale: 0.25               # Sec. 3.6.6: the scaled reward spans [-0.25, 0.25]
sim:
  contacts: full            # ours: feet and fall geometry touch the floor (full | feet | none)
  joint_noise: 0.02         # ours: rad, start-pose jitter
agent:
  hidden: [256, 256]        # ours: the paper does not give its widths
  activation: relu          # ours: the paper does not name its activation
  gamma: 0.5                # Sec. 3.3.3.2: the paper's discount
  l1: 0.0                   # ours: Eq. 5 has an L1 term but no value for it; off
  l2: 0.0                   # ours: Eq. 5 has an L2 term but no value for it; off
  optimizer: sgd            # Eq. 7: plain gradient descent
  learning_rate: 0.001      # ours: Eq. 7's delta, which the paper does not give
  grad_clip: 0.0            # no clipping, as in the paper
  acting_refresh: 100       # ours: Sec. 3.6.7 acts with a stale copy reloaded each simulation
                            # cycle; here a copy refreshed every 100 updates
  target_refresh: 0         # no separate target network, as in the paper
train:
  total_updates: 20000      # ours: about an hour at 4096 envs on one GPU
  mode: replay              # ours: minibatches from a replay memory (Appendix A's DQN); "paper"
                            # is the paper's one update per transition in arrival order (Sec.
                            # 3.3.3.1): num_envs updates one after another per step, no replay
  iterations_per_chunk: 50  # ours, as every key below but the epsilon ones
  updates_per_iteration: 4
  minibatch: 256
  replay_capacity: 262144
  min_replay: 1024
  epsilon_start: 0.75       # Sec. 3.6.4: epsilon 0.75
  epsilon_end: 0.75         # Sec. 3.6.4: constant
  epsilon_decay_updates: 1
  checkpoint_every: 20
  keep_checkpoints: 3
  save_replay: true
  save_env_state: true
  episodes_per_chunk: 1000
