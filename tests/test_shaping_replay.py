"""Shaping in MJX: the step generator driving the low-level env through its own actions, and the
open-loop replay of those actions (``mjxwalk.shaping``). One drive and one replay at a resolution
where walking through the actions is possible (100 Hz, 0.5% steps) are shared by every test."""

from __future__ import annotations

import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import config as config_lib
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.shaping import demo_set, through_actions, tracking

from .conftest import TINY_CONFIG

HZ, FRACTION = 100.0, 0.005
ACTIONS = 2  # the left foot steps forward, then the right comes beside it


@pytest.fixture(scope="module")
def replayed(mj_model, mjx_model):
    cfg = config_lib.load(
        TINY_CONFIG,
        [f"env.control_hz={HZ}", f"env.step_fraction={FRACTION}", "env.command_base=target"],
    )
    low = LowLevelEnv(cfg, mj_model, mjx_model)
    keys = jax.random.split(jax.random.PRNGKey(3), 1)
    ahead = jnp.array([[10.0, 0.0]])
    driven = jax.device_get(through_actions.make_driver(low, ACTIONS)(keys, ahead))
    result = jax.device_get(tracking.make_replayer(low)(keys, driven.codes))
    stats = tracking.summary(
        result, driven.angles, driven.commands, driven.targets, valid=driven.up
    )
    print(f"\nshaping replay at {HZ:g} Hz and {100 * FRACTION:g}%: {stats}")
    return types.SimpleNamespace(low=low, keys=keys, driven=driven, result=result, stats=stats)


def test_the_generator_walks_through_the_low_level_actions(replayed):
    driven = replayed.driven
    assert driven.high_actions.tolist() == [[0, 3]]
    assert driven.up.all()
    periods = 2 * ACTIONS * through_actions.footstep_periods(replayed.low)
    assert driven.codes.shape == (1, periods) and periods == 2 * ACTIONS * 320  # 3.2 s footsteps
    # the actions track the generator's targets to within half a step on average
    assert replayed.stats["command_error_rad"] < 0.5 * FRACTION * 2.4


def test_replaying_the_actions_keeps_atlas_up_and_tracks_within_0_05_rad(replayed):
    assert replayed.result.up.all()
    assert replayed.stats["joint_error_rad"] < 0.05
    # and it walks: the pelvis ends about a step length (0.2 m) ahead, as the generator's own
    # step pair does (0.19 m, docs/step-generator.md)
    pelvis = replayed.result.pelvis[0]  # after each 10 ms period: the first is the start's
    assert 0.15 < pelvis[-1, 0] - pelvis[0, 0] < 0.25
    assert abs(pelvis[-1, 1] - pelvis[0, 1]) < 0.05


def test_the_replay_commands_exactly_what_the_drive_commanded(replayed):
    # command_base target: the servo targets follow from the actions alone
    np.testing.assert_allclose(replayed.result.commands, replayed.driven.commands, atol=1e-6)


def test_a_saved_set_loads_back_only_for_its_config(tmp_path, replayed):
    cfg = replayed.low.config
    demos = demo_set.DemoSet(
        codes=np.asarray(replayed.driven.codes, np.uint32),
        lengths=np.sum(replayed.driven.up, axis=1, dtype=np.int32),
        goals=np.asarray(replayed.driven.goals, np.float32),
        keys=np.asarray(replayed.keys, np.uint32),
        high_actions=np.asarray(replayed.driven.high_actions, np.int32),
        generator_fell=~np.asarray(replayed.driven.up[:, -1]),
        tracking=replayed.stats,
        made_for=demo_set.made_for(dataclasses.replace(cfg, shaping=_one_demo(cfg))),
    )
    path = tmp_path / "demos.npz"
    demo_set.save(path, demos)
    back = demo_set.load(path, dataclasses.replace(cfg, shaping=_one_demo(cfg)))
    np.testing.assert_array_equal(back.codes, demos.codes)
    np.testing.assert_array_equal(back.lengths, [2 * ACTIONS * 320])
    assert back.tracking == demos.tracking
    other = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, control_hz=2.0))
    other = dataclasses.replace(other, shaping=_one_demo(cfg))
    from mjxwalk.errors import UserError

    with pytest.raises(UserError, match=r"was made for control_hz 100\.0, but the config has 2\.0"):
        demo_set.load(path, other)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="cannot be read"):
        demo_set.load(tmp_path / "bad.npz", cfg)
    with pytest.raises(UserError, match="does not exist"):
        demo_set.load(tmp_path / "none.npz", cfg)


def _one_demo(cfg):
    return dataclasses.replace(cfg.shaping, demos=1, demo_actions=ACTIONS)
