"""Baselines on the project's own envs, for side-by-side comparisons with the Q-learner.

- ``continuous``: the low-level env with continuous actions (``ContinuousLowLevel``), the stand
  pose plus a bounded offset per walking joint, through the discrete commands' own path;
- ``settings``: PPO's hyper-parameters (``PPOSettings``) and their ``--set ppo.KEY=VALUE``;
- ``brax_env``: that env as a Brax env (``BraxLowLevelEnv``), for Brax's PPO trainer;
- ``policy``: a trained PPO policy saved to and restored from a run folder, and the
  ``PPOActor`` the evaluation steps it with;
- ``ppo``: ``python -m mjxwalk.baselines.ppo``, the training command;
- ``evaluate_ppo``: ``python -m mjxwalk.baselines.evaluate_ppo``, the trials of
  ``mjxwalk.evaluate`` for a PPO run.

Only ``continuous`` and ``settings`` work without Brax; the rest need the optional extra,
``pip install -e ".[baselines]"``. Nothing in the core package imports this one.
"""
