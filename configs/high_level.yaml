# The paper's high-level phase (Sec. 3.4): six whole-step actions from the step generator, a tiny
# abstract state (goal distance and angle, fallen, which foot is in front, last three actions) and
# the tiered reward of Figure 10, trained by the same Q-learner. Values are the paper's where it
# gives them; the others are marked.
phase: high_level
seed: 0
env:
  num_envs: auto            # 16 on a CPU, 4096 on a GPU
  goal_square: 20.0         # Sec. 4.2: random goals on a 20 m square around the start
  goal_min_distance: 1.0    # ours
  goal_radius: 0.5          # ours
  fall_pelvis_z: 0.6        # ours
  fall_tilt_deg: 60.0       # ours
reward:
  scale: 0.25               # the tiered reward's [-1, 1] scaled to [-0.25, 0.25]
sim:
  contacts: full
  joint_noise: 0.02         # rad, start-pose jitter
gait:                       # ours: the step generator's quasi-static gait (docs/step-generator.md)
  step_length: 0.2
  step_height: 0.03
  stance_width: 0.223
  turn_deg: 10.0            # Sec. 3.4.1: turns of about ten degrees
  turn_creep_deg: 1.2       # ours: planned 1.2 less; the feet creep that much (step-generator.md)
  shift: 1.2
  lift: 0.2
  swing: 0.4
  place: 0.2
  shift_back: 1.2
steps:
  max_actions: 300          # ours: an episode's time limit, in actions
  angle_threshold_deg: 10.0 # ours: Figure 10's "facing the goal"
  safe_mode: false          # Sec. 3.3.2.7: off in training, as in the paper
  explorer: annealing       # Sec. 3.4.3: simulated annealing (Eq. 8-9)
  anneal_iterations: 4      # ours
  anneal_temperature_start: 1.0
  anneal_temperature_end: 0.1
  anneal_decay_updates: 20000
agent:
  hidden: [64, 64]          # ours: the state has 23 values
  activation: relu
  gamma: 0.5                # the paper's discount
  l1: 0.0
  l2: 0.0
  optimizer: adam           # ours: plain SGD (Eq. 7) also works, more slowly
  learning_rate: 0.001
  grad_clip: 0.0
  acting_refresh: 100       # Sec. 3.6.7
  target_refresh: 0
train:
  total_updates: 50000      # Sec. 4.2: 50,000 updates in two weeks
  mode: replay
  # One action lasts several simulated seconds (two footsteps' worth of physics), so env steps
  # are dear and updates cheap: many updates per batched env step.
  iterations_per_chunk: 5
  updates_per_iteration: 16
  minibatch: 256
  replay_capacity: 65536
  min_replay: 512
  epsilon_start: 0.2        # used only with steps.explorer: epsilon
  epsilon_end: 0.2
  epsilon_decay_updates: 1
  checkpoint_every: 20
  keep_checkpoints: 3
  save_replay: true
  save_env_state: true
  episodes_per_chunk: 1000
