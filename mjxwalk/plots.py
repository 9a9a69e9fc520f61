"""Training curves of a run folder as PNG files, with matplotlib's Agg backend.

``write_plots(run_dir, out_dir)`` reads ``metrics.jsonl`` and ``episodes.jsonl`` and writes:

- ``trials.png``: the paper's Figure 14, from ``episodes.jsonl``: the actions performed before
  falling in each logged training episode (the paper's "trials" are its training episodes), and
  each episode's average reward per action.
- ``training.png``: goal rate, TD loss and mean Q against updates, from ``metrics.jsonl``.
- ``reward_terms.png``: each reward term (``reward/<term>``, mean unscaled value per step)
  against updates, and ``reward/fall``, the share of steps that ended in a fall: such a step's
  reward is ``-reward.max_total`` in place of the sum of the terms (Sec. 3.6.6).

Figures are drawn on ``matplotlib.figure.Figure`` with an explicit Agg canvas, never through
``pyplot``, so no GUI backend is touched and the process-wide backend stays as it was.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjxwalk import rundir
from mjxwalk.metrics_log import read_jsonl

DPI = 100
FELL_COLOUR, OTHER_COLOUR, MEAN_COLOUR = "tab:red", "tab:blue", "black"


def series(records: Iterable[dict], key: str, x: str = "update") -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` of one metric, leaving out records where either is missing or not finite
    (a chunk with no finished episode logs ``null``)."""
    xs, ys = [], []
    for record in records:
        a, b = record.get(x), record.get(key)
        if _finite(a) and _finite(b):
            xs.append(float(a))
            ys.append(float(b))
    return np.asarray(xs), np.asarray(ys)


def _finite(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def trial_series(episodes: Sequence[dict]) -> dict[str, np.ndarray]:
    """Per-trial arrays of Figure 14, in log order (trial 1 is the first line).

    Returns:
        ``trial`` (1-based index), ``actions``, ``fell`` (bool) and ``reward_per_action``
        (``return / actions``; NaN for a trial with no action).
    """
    actions = np.asarray([float(e.get("actions") or 0) for e in episodes])
    returns = np.asarray(
        [float(e["return"]) if _finite(e.get("return")) else np.nan for e in episodes]
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        per_action = np.where(actions > 0, returns / np.maximum(actions, 1), np.nan)
    return {
        "trial": np.arange(1, len(episodes) + 1),
        "actions": actions,
        "fell": np.asarray([bool(e.get("fell")) for e in episodes], bool),
        "reward_per_action": per_action,
    }


def running_mean(values: np.ndarray, window: int) -> np.ndarray:
    """The mean of each value and the ``window - 1`` before it (fewer at the start)."""
    values = np.asarray(values, float)
    if values.size == 0:
        return values
    sums = np.cumsum(np.insert(values, 0, 0.0))
    ends = np.arange(1, values.size + 1)
    starts = np.maximum(ends - window, 0)
    return (sums[ends] - sums[starts]) / (ends - starts)


def _new_figure(rows: int, cols: int = 1, size=(8.0, 3.0)):
    fig = Figure(figsize=(size[0] * cols, size[1] * rows), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes.ravel()


def _no_data(ax, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what} logged yet", ha="center", va="center", transform=ax.transAxes)


def _window(n: int) -> int:
    return max(1, min(100, n // 10))


def _running_mean_line(ax, trials: np.ndarray, values: np.ndarray, label: str) -> None:
    """The running mean of ``values`` over a window of a tenth of them (at most 100)."""
    w = _window(len(values))
    ax.plot(trials, running_mean(values, w), c=MEAN_COLOUR, lw=1, label=f"{label} ({w})")


def plot_trials(episodes: Sequence[dict], path: Path) -> Path:
    """Figure 14: actions before falling, and average reward, per trial."""
    fig, (top, bottom) = _new_figure(2)
    s = trial_series(episodes)
    fell = s["fell"]
    if len(episodes):
        top.scatter(s["trial"][fell], s["actions"][fell], s=8, c=FELL_COLOUR, label="fell")
        if np.any(~fell):
            top.scatter(
                s["trial"][~fell],
                s["actions"][~fell],
                s=8,
                facecolors="none",
                edgecolors=OTHER_COLOUR,
                label="did not fall (goal or time limit)",
            )
        if np.any(fell):
            _running_mean_line(top, s["trial"][fell], s["actions"][fell], "running mean of falls")
        top.legend(loc="upper left", fontsize="small")
        ok = np.isfinite(s["reward_per_action"])
        bottom.scatter(s["trial"][ok], s["reward_per_action"][ok], s=8, c=OTHER_COLOUR)
        if np.any(ok):
            _running_mean_line(bottom, s["trial"][ok], s["reward_per_action"][ok], "running mean")
            bottom.legend(loc="upper left", fontsize="small")
    else:
        _no_data(top, "finished episode")
        _no_data(bottom, "finished episode")
    top.set(title="Actions performed before falling, per training episode", ylabel="actions")
    bottom.set(
        title="Average reward per training episode",
        xlabel="training episode (as logged in episodes.jsonl, in order)",
        ylabel="return / actions (scaled)",
    )
    fig.savefig(path)
    return path


def _curves(axes, metrics: Sequence[dict], panels: Sequence[tuple[str, str, str]]) -> None:
    """One curve per panel: ``(metrics key, title, y label)``, against updates."""
    for ax, (key, title, ylabel) in zip(axes, panels, strict=True):
        x, y = series(metrics, key)
        if x.size:
            ax.plot(x, y, marker="." if x.size < 50 else None, lw=1)
        else:
            _no_data(ax, key)
        ax.set(title=title, xlabel="updates", ylabel=ylabel)


def plot_training(metrics: Sequence[dict], path: Path) -> Path:
    """Goal rate, loss and mean Q against updates."""
    panels = (
        ("goal_rate", "Goal rate of the chunk's episodes", "share reaching the goal"),
        ("loss", "TD loss (chunk mean)", "loss"),
        ("q_mean", "Mean Q of the updates' minibatches", "Q (scaled reward)"),
    )
    fig, axes = _new_figure(len(panels))
    _curves(axes, metrics, panels)
    fig.savefig(path)
    return path


def goal_panel(metrics: Sequence[dict]) -> tuple[str, str, str]:
    """``(key, title, ylabel)`` of the goals panel: goals reached per episode where the run
    logged it, else (runs from before it) the goal rate. The two are equal when a goal ends its
    episode; only the first counts the goals of ``env.on_goal: next``, whose episodes go on."""
    if any(m.get("goals_per_episode") is not None for m in metrics):
        return ("goals_per_episode", "Goals reached per episode (chunk mean)", "goals")
    return ("goal_rate", "Goal rate of the chunk's episodes", "share reaching the goal")


def plot_figure14_chunks(metrics: Sequence[dict], path: Path) -> Path:
    """Figure 14 from the per-chunk means of ``metrics.jsonl``: actions performed before
    falling, the mean episode return, and the goal rate, against updates. For runs too large to
    keep ``episodes.jsonl`` (a GPU run logs hundreds of thousands of episodes)."""
    panels = (
        ("actions_before_fall_mean", "Actions performed before falling (chunk mean)", "actions"),
        ("episode_return_mean", "Episode return (chunk mean, scaled)", "return"),
        goal_panel(metrics),
    )
    fig, axes = _new_figure(len(panels))
    _curves(axes, metrics, panels)
    fig.savefig(path)
    return path


def reward_terms(metrics: Sequence[dict]) -> list[str]:
    """The ``reward/<term>`` keys the records hold, in first-seen order."""
    seen: dict[str, None] = {}
    for record in metrics:
        for key in record:
            if key.startswith("reward/"):
                seen.setdefault(key, None)
    return list(seen)


def reward_panel(key: str) -> tuple[str, str, str]:
    """The panel of one ``reward/<term>`` key: ``(key, title, y label)``. ``reward/fall`` is no
    term but the share of steps that fell, whose reward replaces the terms' sum."""
    if key == "reward/fall":
        return key, "reward/fall: steps that fell (reward -max_total instead)", "share of steps"
    return key, f"{key} (mean per step, unscaled)", "term value"


def plot_reward_terms(metrics: Sequence[dict], path: Path) -> Path:
    """One panel per reward term against updates."""
    terms = reward_terms(metrics) or ["reward/time"]
    cols = 2
    rows = math.ceil(len(terms) / cols)
    fig, axes = _new_figure(rows, cols, size=(5.0, 2.6))
    panels = [reward_panel(key) for key in terms]
    _curves(axes[: len(terms)], metrics, panels)
    for ax in axes[len(terms) :]:
        ax.set_visible(False)
    fig.savefig(path)
    return path


def write_plots(run_dir: str | Path, out_dir: str | Path) -> list[Path]:
    """Writes the three PNG files of a run folder's logs into ``out_dir`` (created).

    Raises:
        UserError: ``metrics.jsonl`` or ``episodes.jsonl`` is missing.
    """
    run = rundir.RunDir(Path(run_dir))
    metrics = read_jsonl(run.metrics_path)
    episodes = read_jsonl(run.episodes_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [
        plot_trials(episodes, out / "trials.png"),
        plot_training(metrics, out / "training.png"),
        plot_reward_terms(metrics, out / "reward_terms.png"),
    ]


__all__ = [
    "goal_panel",
    "plot_figure14_chunks",
    "reward_panel",
    "reward_terms",
    "running_mean",
    "series",
    "trial_series",
    "write_plots",
]
