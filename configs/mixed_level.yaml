# The paper's mixed-level phase (Sec. 3.5): the six whole-step actions and the tiered reward of the
# high level, with the low-level state (joints, centre of mass and pressure, support polygon, feet,
# contacts, goal, fallen) and the last three actions in place of the foot flags. The paper halted
# it after 175,000 updates (Sec. 4.3). A value with a section number is the paper's; "ours" marks
# every value the paper does not give (docs/paper-map.md, "Departures"). Ours too, though not
# keys: the step generator itself (docs/step-generator.md), the tiered reward's units (the angle
# tier's change over one turn's 10 degrees, the distance tier's over the 0.1 m a stepping action
# moves the pelvis, each clipped to [-1, 1]: Figure 10 gives the tiers, not their scale), the
# state's fixed per-entry scale and its clip at +-5 (mjxwalk.env.observe.OBS_CLIP).
phase: mixed_level
seed: 0                     # ours
env:
  num_envs: auto            # ours: 16 on a CPU, 4096 on a GPU (the paper ran one simulation)
  goal_square: 20.0         # Sec. 4.2: random goals on a 20 m square around the start
  goal_min_distance: 1.0    # ours
  goal_radius: 0.5          # ours
  fall_pelvis_z: 0.6        # ours
  fall_tilt_deg: 60.0       # ours
reward:
  scale: 0.25               # ours: the tiered reward's [-1, 1] scaled to [-0.25, 0.25], as
                            # Sec. 3.6.6 scales the low level's
sim:
  contacts: full            # ours
  joint_noise: 0.02         # ours: rad, start-pose jitter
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
  explorer: annealing       # ours: Sec. 3.4.3 explores by epsilon-greedy and simulated annealing
                            # (Eq. 8-9); here annealing alone (epsilon is the other choice)
  anneal_iterations: 4      # ours
  anneal_temperature_start: 1.0  # ours: the paper gives no temperatures or schedule
  anneal_temperature_end: 0.1    # ours
  anneal_decay_updates: 20000    # ours: linear cooling over 20,000 updates
agent:
  hidden: [256, 256]        # ours: the state has 196 values
  activation: relu          # ours
  gamma: 0.5                # Sec. 3.3.3.2: the paper's discount
  l1: 0.0                   # ours: Eq. 5 has an L1 term but no value for it; off
  l2: 0.0                   # ours: Eq. 5 has an L2 term but no value for it; off
  optimizer: adam           # ours: plain SGD (Eq. 7) also works, more slowly
  learning_rate: 0.001      # ours: the paper gives no learning rate
  grad_clip: 0.0            # no clipping, as in the paper
  acting_refresh: 100       # ours: Sec. 3.6.7's stale copy, refreshed every 100 updates
  target_refresh: 0         # no separate target network, as in the paper
train:
  total_updates: 175000     # Sec. 4.3: halted after about 175,000 updates
  mode: replay              # ours: minibatches from a replay memory (Appendix A's DQN); "paper"
                            # is the paper's one update per transition in arrival order (Sec.
                            # 3.3.3.1): one update per action, not the 16 per step below
  # One action lasts several simulated seconds (two footsteps' worth of physics), so env steps
  # are dear and updates cheap: many updates per batched env step. Ours, as every key below.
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
