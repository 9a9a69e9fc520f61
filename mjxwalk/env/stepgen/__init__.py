"""The step generator: a quasi-static footstep -> joint position targets for all 30 servos.

The paper's high-level actions (Sec. 3.4.1) as footsteps for Atlas, executed in MJX under
feedback, in three layers:

- ``plan``: the open-loop footstep (``GaitParams``, ``StepRequest``, ``targets_at``,
  ``trajectory``) and the actions' footsteps (``paper_request``, ``turn_requests``,
  ``action_requests``); pure ``jnp``, no simulator.
- ``feedback``: what is measured (``measure``) and the corrections the soft MuJoCo floor makes
  necessary (``closed_loop_targets``: ``track_feet``, ``balance_shift``, ``level_pelvis``).
- ``rollout``: one footstep or one high-level action stepped in MJX (``rollout_footstep``,
  ``rollout_action``, ``action_steps``).

The robot's numbers (the ``stand`` targets, the upper body's mass and CoM, the sole centre) are
``mjxwalk.atlas``'s; the legs come from ``mjxwalk.env.leg_ik``. docs/step-generator.md says what
is measured in MJX, what was tried, and what would make it better. Every public name is
re-exported here, so ``from mjxwalk.env import stepgen`` and ``stepgen.rollout_action`` work.
"""

from mjxwalk.env.stepgen.feedback import (
    BalanceGains,
    ControlMemory,
    Measurement,
    balance_shift,
    closed_loop_targets,
    com_error,
    com_state,
    control_start,
    control_step,
    level_pelvis,
    measure,
    measured_crouch,
    measured_start,
    requests_from,
    start_weight,
    track_feet,
)
from mjxwalk.env.stepgen.plan import (
    GaitParams,
    StepRequest,
    action_requests,
    num_samples,
    paper_request,
    planned_com,
    replan,
    smoothstep,
    step_request,
    targets_at,
    trajectory,
    turn_requests,
)
from mjxwalk.env.stepgen.rollout import (
    FootstepTrace,
    action_steps,
    rollout_action,
    rollout_footstep,
)

__all__ = [
    "BalanceGains",
    "ControlMemory",
    "FootstepTrace",
    "GaitParams",
    "Measurement",
    "StepRequest",
    "action_requests",
    "action_steps",
    "balance_shift",
    "closed_loop_targets",
    "com_error",
    "com_state",
    "control_start",
    "control_step",
    "level_pelvis",
    "measure",
    "measured_crouch",
    "measured_start",
    "num_samples",
    "paper_request",
    "planned_com",
    "replan",
    "requests_from",
    "rollout_action",
    "rollout_footstep",
    "smoothstep",
    "start_weight",
    "step_request",
    "targets_at",
    "track_feet",
    "trajectory",
    "turn_requests",
]
