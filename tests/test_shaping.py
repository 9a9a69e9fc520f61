"""Shaping (Sec. 3.6.4): conversion of targets to actions, the walk-to-goal rule, the sampling at
the command rate, and the shaping explorer. No MJX here; the recording and replay in the env are
in ``test_shaping_replay.py``."""

from __future__ import annotations

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct as flax_struct

from mjxwalk import actions
from mjxwalk.shaping import convert, record
from mjxwalk.shaping.explorer import Shaping

KEEP, UP, DOWN = 0, 1, -1


def _one_joint_case():
    """Joint 0 of range [0, 1] with steps of 0.1, from 0.5, and targets chosen so that every
    rule of the conversion decides once (hand-computed)."""
    targets = [0.62, 0.67, 0.44, 0.45, 1.5, 1.5, 0.93, 0.03]
    # 0.62: up 0.6 (0.02 away) beats keep 0.5 (0.12)
    # 0.67: up 0.7 (0.03) beats keep 0.6 (0.07)
    # 0.44: from 0.7, down 0.6 (0.16) beats keep (0.26)
    # 0.45: from 0.6, down 0.5 (0.05) beats keep (0.15)
    # 1.5: up 0.6, then up 0.7 (far above: one step at a time)
    # 0.93: from 0.7, up 0.8 (0.13) beats keep (0.23)
    # 0.03: down 0.7 (0.67) beats keep (0.77)
    directions = [UP, UP, DOWN, DOWN, UP, UP, UP, DOWN]
    commands = [0.6, 0.7, 0.6, 0.5, 0.6, 0.7, 0.8, 0.7]
    return targets, directions, commands


def _as_walking(values, fill):
    """(K,) values for joint 0 -> (K, 15), the other joints at ``fill``."""
    out = np.full((len(values), actions.NUM_JOINTS), fill, np.float32)
    out[:, 0] = values
    return out


def test_conversion_of_a_constructed_trajectory_is_exact():
    targets, directions, commands = _one_joint_case()
    joint_range = np.tile(np.array([[0.0, 1.0]], np.float32), (actions.NUM_JOINTS, 1))
    # joints 1-14 sit at their start: keep, except joint 1, which must clip at the upper limit
    t = _as_walking(targets, 0.5)
    t[:, 1] = 5.0
    start = np.full(actions.NUM_JOINTS, 0.5, np.float32)
    start[1] = 0.95
    out = convert.convert(t, start, joint_range, 0.1)
    want = np.zeros((len(targets), actions.NUM_JOINTS), np.float32)
    want[:, 0] = directions
    want[0, 1] = UP  # 0.95 -> clipped to 1.0, nearer 5.0 than 0.95; then keep holds 1.0 (a tie)
    np.testing.assert_array_equal(np.asarray(out.directions), want)
    np.testing.assert_array_equal(np.asarray(out.codes), np.asarray(actions.encode(want)))
    np.testing.assert_allclose(np.asarray(out.commands)[:, 0], commands, atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.commands)[:, 1], 1.0)


def test_a_tie_keeps():
    joint_range = np.tile(np.array([[0.0, 1.0]], np.float32), (actions.NUM_JOINTS, 1))
    # halfway between keep (0.5) and up (0.625), in values that float32 holds exactly
    start = np.full(actions.NUM_JOINTS, 0.5, np.float32)
    targets = np.full((1, actions.NUM_JOINTS), 0.5625, np.float32)  # 0.5 + 0.125 / 2
    out = convert.convert(targets, start, joint_range, 0.125)
    np.testing.assert_array_equal(np.asarray(out.directions), 0.0)


def test_measured_base_steps_from_the_measured_angles():
    joint_range = np.tile(np.array([[0.0, 1.0]], np.float32), (actions.NUM_JOINTS, 1))
    start = np.full(actions.NUM_JOINTS, 0.5, np.float32)
    targets = _as_walking([0.75, 0.75, 0.3], 0.5)
    bases = _as_walking([0.5, 0.58, 0.5], 0.5)
    # k0: base 0.5: up 0.6 (0.15) beats keep-hold 0.5 (0.25) -> up, command 0.6
    # k1: base 0.58 (the servo lagged): up 0.68 (0.07) beats hold 0.6 (0.15) -> up, 0.68
    # k2: base 0.5: down 0.4 (0.1) beats hold 0.68 (0.38) -> down, 0.4
    hold = convert.convert(targets, start, joint_range, 0.1, bases)
    np.testing.assert_array_equal(np.asarray(hold.directions)[:, 0], [UP, UP, DOWN])
    np.testing.assert_allclose(np.asarray(hold.commands)[:, 0], [0.6, 0.68, 0.4], atol=1e-6)
    # keep_target measured: a kept joint takes the base; k0 target 0.52 -> keep at 0.5
    kept = convert.convert(
        _as_walking([0.52, 0.6, 0.6], 0.5), start, joint_range, 0.1, bases, keep_measured=True
    )
    np.testing.assert_array_equal(np.asarray(kept.directions)[:, 0], [KEEP, KEEP, UP])
    np.testing.assert_allclose(np.asarray(kept.commands)[:, 0], [0.5, 0.58, 0.6], atol=1e-6)


@pytest.mark.parametrize(
    ("last", "angle", "expected"),
    [
        (-1, 0.0, 0),  # start, goal ahead: left foot forward
        (0, 1.0, 3),  # left is ahead: the right comes beside it, whatever the goal
        (1, -1.0, 2),  # right is ahead: the left comes beside it
        (3, 0.05, 0),  # feet together, right moved last: lead with the left
        (2, 0.05, 1),  # left moved last: lead with the right
        (3, 0.5, 4),  # goal 29 degrees to the left: turn left
        (4, -0.5, 5),  # to the right: turn right
        (5, 0.1, 0),  # within 10 degrees after a turn: walk, left first
    ],
)
def test_toward_goal(last, angle, expected):
    assert int(record.toward_goal(last, jnp.float32(angle), np.radians(10.0))) == expected


def test_sampling_at_the_command_rate_takes_each_interval_end():
    d, n = 2, 10
    steps = np.arange(n, dtype=np.float32)
    commands = np.broadcast_to(steps[None, :, None], (d, n, actions.NUM_JOINTS))
    rec = record.Recording(
        keys=np.zeros((d, 2), np.uint32),
        goals=np.zeros((d, 2), np.float32),
        high_actions=np.zeros((d, 1), np.int32),
        start_command=np.full((d, actions.NUM_JOINTS), -1.0, np.float32),
        start_angles=np.full((d, actions.NUM_JOINTS), -2.0, np.float32),
        commands=commands,
        angles=commands + 100.0,
        fell=np.zeros(d, bool),
    )
    s = record.at_command_rate(rec, 3)  # intervals [0, 3), [3, 6), [6, 9); step 9 is dropped
    np.testing.assert_array_equal(np.asarray(s.targets)[0, :, 0], [2.0, 5.0, 8.0])
    np.testing.assert_array_equal(np.asarray(s.angles)[1, :, 0], [102.0, 105.0, 108.0])
    np.testing.assert_array_equal(np.asarray(s.bases)[0, :, 0], [-2.0, 102.0, 105.0])
    with pytest.raises(ValueError, match="no interval"):
        record.at_command_rate(rec, 11)


# --- the shaping explorer ---------------------------------------------------------------------

D, K = 3, 5


def _demos():
    rng = np.random.default_rng(0)
    codes = np.asarray(actions.encode(rng.integers(-1, 2, (D, K, actions.NUM_JOINTS))))
    goals = np.array([[5.0, 0.0], [0.0, 5.0], [-5.0, -5.0]], np.float32)
    return codes, goals


@flax_struct.dataclass
class _EpisodeView:
    """The two fields of an env state the shaping explorer reads."""

    goal: jax.Array
    steps: jax.Array


def _states(goals, steps):
    return _EpisodeView(jnp.asarray(goals, jnp.float32), jnp.asarray(steps, jnp.int32))


def _call(shaping, key, goals, steps):
    n = len(steps)
    return jax.vmap(shaping)(jax.random.split(key, n), _states(goals, steps))


def test_shaping_with_probability_one_returns_the_demonstration_action():
    codes, goals = _demos()
    shaping = Shaping(jnp.asarray(codes), jnp.asarray(goals), probability=1.0, mutation=0.0)
    # episode goals nearest to demonstrations 0, 1, 2, 0, and one past the demonstration's end
    ep_goals = np.array([[4.0, 1.0], [1.0, 4.0], [-3.0, -4.0], [9.0, 0.0], [0.0, 5.0]])
    ep_steps = np.array([0, 2, 4, 3, K])
    action, shaped, demo = _call(shaping, jax.random.PRNGKey(0), ep_goals, ep_steps)
    np.testing.assert_array_equal(np.asarray(shaped), [True, True, True, True, False])
    want = [codes[0, 0], codes[1, 2], codes[2, 4], codes[0, 3]]
    np.testing.assert_array_equal(np.asarray(action)[:4], want)
    np.testing.assert_array_equal(np.asarray(demo)[:4], want)


def test_a_demonstration_ends_where_the_generator_fell():
    codes, goals = _demos()
    lengths = jnp.array([2, K, 0], jnp.int32)
    shaping = Shaping(jnp.asarray(codes), jnp.asarray(goals), lengths=lengths, probability=1.0)
    ep_goals = np.array([[5.0, 0.0], [5.0, 0.0], [0.0, 5.0], [-5.0, -5.0]])
    _, shaped, _ = _call(shaping, jax.random.PRNGKey(0), ep_goals, np.array([1, 2, 4, 0]))
    np.testing.assert_array_equal(np.asarray(shaped), [True, False, True, False])


@pytest.mark.parametrize("mutation", [1.0, 0.3])
def test_mutation_changes_joints_at_the_expected_rate(mutation):
    codes, goals = _demos()
    shaping = Shaping(jnp.asarray(codes), jnp.asarray(goals), probability=1.0, mutation=mutation)
    n = 4000
    ep_goals = np.tile(goals[:1], (n, 1))
    action, shaped, demo = _call(shaping, jax.random.PRNGKey(1), ep_goals, np.zeros(n, np.int32))
    assert bool(jnp.all(shaped))
    np.testing.assert_array_equal(np.asarray(demo), codes[0, 0])
    differ = np.asarray(actions.fields(action) != actions.fields(demo))
    # a redrawn joint keeps its choice one time in three
    expected = mutation * 2 / 3
    bound = 5 * np.sqrt(expected * (1 - expected) / differ.size)  # 5 sigma: a flake in 3.5e6
    assert abs(differ.mean() - expected) < bound
    assert np.all(np.asarray(actions.invalid_fields(action)) == 0)


def test_one_coin_per_episode_or_per_step():
    codes, goals = _demos()
    n = 4000
    rng = np.random.default_rng(2)
    ep_goals = rng.uniform(-10, 10, (n, 2)).astype(np.float32)
    per_episode = Shaping(jnp.asarray(codes), jnp.asarray(goals), probability=0.5, per="episode")
    first = np.asarray(_call(per_episode, jax.random.PRNGKey(3), ep_goals, np.zeros(n))[1])
    later = np.asarray(_call(per_episode, jax.random.PRNGKey(4), ep_goals, np.full(n, 2))[1])
    np.testing.assert_array_equal(first, later)  # the episode's coin, whatever the step or key
    assert abs(first.mean() - 0.5) < 5 * np.sqrt(0.25 / n)
    per_step = Shaping(jnp.asarray(codes), jnp.asarray(goals), probability=0.5, per="step")
    a = np.asarray(_call(per_step, jax.random.PRNGKey(3), ep_goals, np.zeros(n))[1])
    b = np.asarray(_call(per_step, jax.random.PRNGKey(4), ep_goals, np.zeros(n))[1])
    assert abs(a.mean() - 0.5) < 5 * np.sqrt(0.25 / n)
    assert abs((a == b).mean() - 0.5) < 5 * np.sqrt(0.25 / n)  # independent coins per step


def test_shaping_refuses_bad_settings():
    codes, goals = _demos()
    with pytest.raises(ValueError, match="per must be one of"):
        Shaping(jnp.asarray(codes), jnp.asarray(goals), per="chunk")
    with pytest.raises(ValueError, match="mutation must be in"):
        Shaping(jnp.asarray(codes), jnp.asarray(goals), mutation=1.5)


def _standing(contact, com_xy):
    from mjxwalk.env import observe

    corners = observe.NUM_CORNERS
    square = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1]], np.float32)
    support = np.zeros((corners, 2), np.float32)
    support[:4] = square
    mask = np.zeros(corners, bool)
    mask[:4] = True
    return types.SimpleNamespace(
        foot_contact=jnp.asarray(contact),
        com=jnp.asarray([*com_xy, 0.9], jnp.float32),
        support_xy=jnp.asarray(support),
        support_mask=jnp.asarray(mask),
    )


@pytest.mark.parametrize(
    ("contact", "com_xy", "expected"),
    [
        ((True, False), (0.1, 0.05), True),  # on the left foot, the CoM over its sole
        ((False, True), (0.1, 0.05), True),  # the same on the right
        ((True, True), (0.1, 0.05), False),  # both feet down: no weight shift yet
        ((True, False), (0.3, 0.05), False),  # one foot, but the CoM beyond its sole
        ((False, False), (0.1, 0.05), False),  # in the air
    ],
)
def test_weight_shift_milestone(contact, com_xy, expected):
    from mjxwalk.env import episode

    assert bool(episode.weight_shifted(_standing(contact, com_xy))) is expected


def test_demos_cli_errors_are_one_line(tmp_path):
    from .conftest import REPO, TINY_CONFIG, run_python

    existing = tmp_path / "demos.npz"
    existing.write_bytes(b"keep me")
    cases = [
        (["--config", str(TINY_CONFIG), "--out", str(existing)], "exists; pass --overwrite"),
        (
            ["--config", str(TINY_CONFIG), "--out", str(tmp_path / "d.txt")],
            "--out must end in .npz",
        ),
        (
            ["--config", str(TINY_CONFIG), "--out", str(tmp_path / "no" / "d.npz")],
            "the folder of --out",
        ),
        (
            [
                "--config",
                str(REPO / "configs" / "high_level.yaml"),
                "--out",
                str(tmp_path / "h.npz"),
            ],
            "demonstrations are low-level actions",
        ),
        (["--config", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "n.npz")], "none.yaml"),
    ]
    for args, message in cases:
        result = run_python("-m", "mjxwalk.demos", *args)
        assert result.returncode == 2, result.stderr
        assert "Traceback" not in result.stderr
        (line,) = result.stderr.strip().splitlines()
        assert line.startswith("mjxwalk.demos: error: ") and message in line, line
    assert existing.read_bytes() == b"keep me"
