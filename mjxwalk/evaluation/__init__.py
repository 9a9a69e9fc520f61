"""The evaluation of a trained run, behind ``python -m mjxwalk.evaluate`` (the CLI's flags).

- ``run``: restore a run's config and checkpoint (``load_config``, ``load_policy``) and run one
  evaluation (``evaluate``; ``evaluate_policy`` for a policy restored otherwise).
- ``rollout``: the trials on the device (``make_rollout``, ``run_trials``, ``eval_steps``).
- ``report``: the table, summary, JSON and video (``trial_rows``, ``summarise``,
  ``by_goal_bearing``, ``format_table``, ``format_summary``, ``format_bearings``, ``write_json``,
  ``open_video``, ``render_trial``).

The public names are re-exported here: ``from mjxwalk import evaluation``.
"""

from mjxwalk.evaluation.report import (
    COLUMNS,
    Video,
    by_goal_bearing,
    format_bearings,
    format_summary,
    format_table,
    open_video,
    render_trial,
    summarise,
    trial_rows,
    write_json,
)
from mjxwalk.evaluation.rollout import (
    PROGRESS_SEGMENTS,
    Rollout,
    eval_steps,
    make_rollout,
    run_trials,
)
from mjxwalk.evaluation.run import (
    Policy,
    evaluate,
    evaluate_policy,
    load_config,
    load_policy,
    trial_config,
    with_goal_distance,
    with_goal_flags,
    with_goal_sight,
)

__all__ = [
    "COLUMNS",
    "PROGRESS_SEGMENTS",
    "Policy",
    "Rollout",
    "Video",
    "by_goal_bearing",
    "eval_steps",
    "evaluate",
    "evaluate_policy",
    "format_bearings",
    "format_summary",
    "format_table",
    "load_config",
    "load_policy",
    "make_rollout",
    "open_video",
    "render_trial",
    "run_trials",
    "summarise",
    "trial_config",
    "trial_rows",
    "with_goal_distance",
    "with_goal_flags",
    "with_goal_sight",
    "write_json",
]
