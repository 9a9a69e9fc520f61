# The low level with a recipe meant to walk (issue 16). What makes it the paper's low level stays:
# the 15 walking joints each take one of three commands (the 2-bit code of Sec. 3.6.1), the
# action is chosen joint by joint, and the agent learns by Q-learning from the low-level state
# (Sec. 3.6.2). Everything marked "beyond" departs from the paper; configs/low_level.yaml keeps
# the paper's settings. benchmarks/RESULTS.md (sections 9-13) has what they did.
phase: low_level
seed: 0
env:
  num_envs: auto            # 16 on a CPU, 4096 on a GPU
  control_hz: 50.0          # beyond: a decision every 20 ms (every fast humanoid recipe), not 2 Hz
  step_fraction: 0.1        # beyond: the offset of + and -, 10% of the joint's range
  command_base: stand       # beyond: targets are the stand pose +- the offset (keep = stand)
  keep_target: hold
  history: 4                # beyond: the last 4 actions (80 ms), not 10
  episode_seconds: 30.0     # beyond: shorter episodes, more starts per GPU minute
  goal_square: 12.0         # beyond: goals 1 to 8.5 m away (the evaluation's are 5 m)
  goal_min_distance: 1.0
  goal_radius: 0.5
  goal_terminal: false      # beyond: reaching the goal ends the episode but bootstraps
  observation_frame: body   # beyond: CoM, CoP, support polygon and feet seen from the pelvis,
                            # plus its tilt and velocity (an IMU): the same state anywhere
  fall_pelvis_z: 0.6
  fall_tilt_deg: 60.0
  contact_height: 0.005
  contact_force: 1.0
reward:                     # the paper's terms (Eq. 10-16), plus progress
  time_start: 60.0
  time_rate: 0.1
  distance: 15.0
  angle: 15.0
  gradual: 15.0
  stability: 15.0
  joint_angle: 15.0
  joint_torque: 15.0
  angle_margin: 0.1
  torque_margin: 0.2
  progress: 150.0           # beyond: pays each step's approach to the goal, full at 0.5 m/s
  progress_speed: 0.5
  scale: 0.25
sim:
  contacts: full
  joint_noise: 0.02
agent:
  value: factorised         # beyond: Q is the mean of per-joint utilities; exact argmax (DecQN)
  hidden: [512, 512]
  layer_norm: true          # beyond
  activation: relu
  gamma: 0.99               # beyond: about 2 s ahead at 50 Hz (the paper's 0.5 is 40 ms here)
  n_step: 3                 # beyond: 3-step returns
  double_q: true            # beyond
  l1: 0.0
  l2: 0.0
  optimizer: adam           # beyond
  learning_rate: 0.0003
  grad_clip: 10.0
  acting_refresh: 16        # every iteration's updates reach the actors at once
  target_refresh: 200       # beyond: a target network, refreshed every 200 updates
train:
  total_updates: 200000
  mode: replay
  iterations_per_chunk: 50  # 50 env steps of every env (1 s of robot time) per chunk
  updates_per_iteration: 16 # beyond: many updates per env step; cheap next to the physics
  minibatch: 2048           # beyond: large minibatches
  replay_capacity: 1048576
  min_replay: 65536
  epsilon_start: 0.5        # beyond: epsilon decays from 0.5 to 0.05
  epsilon_end: 0.05
  epsilon_decay_updates: 20000
  checkpoint_every: 20
  keep_checkpoints: 3
  save_replay: false        # 2 GB at 1M transitions: resumed runs refill it
  save_env_state: false
  episodes_per_chunk: 1000
