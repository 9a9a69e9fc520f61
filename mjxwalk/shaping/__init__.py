"""Shaping (Sec. 3.6.4): step-generator demonstrations as low-level actions, with mutations.

- ``record``: the step generator walking toward a goal, from a low-level episode's start;
- ``convert``: recorded servo targets -> the keep / +step / -step actions that track them;
- ``tracking``: the converted actions replayed open loop in the env, and their error;
- ``demo_set``: all of it as one file per config (``demos.npz``), built on demand;
- ``explorer``: the shaping explorer that feeds the demonstrations, mutated, to the learner.
"""
