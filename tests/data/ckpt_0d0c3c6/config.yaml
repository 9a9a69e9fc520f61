phase: low_level
seed: 0
env:
  num_envs: 4
  control_hz: 2.0
  step_fraction: 0.05
  command_base: measured
  keep_target: hold
  history: 10
  episode_seconds: 600.0
  goal_square: 20.0
  goal_min_distance: 1.0
  goal_radius: 0.5
  fall_pelvis_z: 0.6
  fall_tilt_deg: 60.0
  contact_height: 0.005
  contact_force: 1.0
reward:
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
  scale: 0.25
sim:
  contacts: full
  joint_noise: 0.02
agent:
  hidden:
  - 32
  - 32
  activation: relu
  gamma: 0.5
  l1: 0.0
  l2: 0.0
  optimizer: sgd
  learning_rate: 0.01
  grad_clip: 0.0
  acting_refresh: 2
  target_refresh: 0
train:
  total_updates: 12
  mode: replay
  iterations_per_chunk: 2
  updates_per_iteration: 2
  minibatch: 8
  replay_capacity: 64
  min_replay: 4
  epsilon_start: 0.75
  epsilon_end: 0.75
  epsilon_decay_updates: 1
  checkpoint_every: 1
  keep_checkpoints: 1
  save_replay: false
  save_env_state: false
  episodes_per_chunk: 16
  devices: auto
  replay_groups: auto
gait:
  step_length: 0.2
  step_height: 0.03
  stance_width: 0.223
  turn_deg: 10.0
  turn_creep_deg: 1.8
  shift: 1.2
  lift: 0.2
  swing: 0.4
  place: 0.2
  shift_back: 1.2
steps:
  max_actions: 300
  angle_threshold_deg: 10.0
  safe_mode: false
  explorer: epsilon
  anneal_iterations: 4
  anneal_temperature_start: 1.0
  anneal_temperature_end: 0.1
  anneal_decay_updates: 20000
shaping:
  enabled: false
  probability: 0.5
  per: episode
  mutation: 0.05
  demos: 16
  demo_actions: 12
  demo_file: ''
