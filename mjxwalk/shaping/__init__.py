"""Shaping (Sec. 3.6.4): step-generator demonstrations as low-level actions, with mutations.

- ``record``: the step generator walking toward a goal, from a low-level episode's start, at the
  physics rate (for the open-loop comparison);
- ``convert``: recorded servo targets -> the keep / +step / -step actions that track them;
- ``through_actions``: the generator driving the env through those actions, closed loop (how
  demonstrations are recorded);
- ``tracking``: the converted actions replayed open loop in the env, and their error;
- ``demo_set``: all of it as one file per config (``demos.npz``), built on demand;
- ``explorer``: the shaping explorer that feeds the demonstrations, mutated, to the learner.
"""
