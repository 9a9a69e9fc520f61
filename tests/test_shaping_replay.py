"""Shaping in MJX: the step generator recorded in the low-level env, its conversion to actions,
and their open-loop replay (``mjxwalk.shaping``). One recording and one replay at the finest
resolution we test (100 Hz, 0.5% steps) are shared by every test here."""

from __future__ import annotations

import dataclasses
import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxwalk import config as config_lib
from mjxwalk.env.low_level import LowLevelEnv
from mjxwalk.shaping import demo_set, record, tracking

from .conftest import TINY_CONFIG

HZ, FRACTION = 100.0, 0.005
ACTIONS = 1  # the left foot steps forward: 6.4 s


@pytest.fixture(scope="module")
def replayed(mj_model, mjx_model):
    cfg = config_lib.load(
        TINY_CONFIG,
        [f"env.control_hz={HZ}", f"env.step_fraction={FRACTION}", "env.command_base=target"],
    )
    low = LowLevelEnv(cfg, mj_model, mjx_model)
    keys = jax.random.split(jax.random.PRNGKey(3), 1)
    ahead = jnp.array([[10.0, 0.0]])
    rec = jax.device_get(record.make_recorder(low, ACTIONS)(keys, ahead))
    sampled, conversion = demo_set.convert_recording(low, rec)
    result = jax.device_get(tracking.make_replayer(low)(keys, conversion.codes))
    stats = tracking.summary(result, sampled.angles, conversion.commands, sampled.targets)
    print(f"\nshaping replay at {HZ:g} Hz and {100 * FRACTION:g}%: {stats}")
    return types.SimpleNamespace(
        low=low, rec=rec, sampled=sampled, conversion=conversion, result=result, stats=stats
    )


def test_the_generator_walks_forward_in_the_low_level_env(replayed):
    rec = replayed.rec
    assert rec.high_actions.tolist() == [[0]]
    assert not rec.fell.any()
    n = replayed.low.substeps * replayed.sampled.targets.shape[1]
    assert rec.commands.shape == (1, n, 15)


def test_the_env_commands_what_the_conversion_predicted(replayed):
    # command_base target: the chain of servo targets is known in advance, so while the replay
    # is up the env's commands equal the conversion's, to float rounding
    up = replayed.result.up[0]
    assert up[:100].all()
    np.testing.assert_allclose(
        replayed.result.commands[0][up], replayed.conversion.commands[0][up], atol=1e-5
    )


def test_converted_actions_track_the_recording_within_0_05_rad(replayed):
    # the mean absolute walking-joint error over every interval before any fall
    assert replayed.stats["joint_error_rad"] < 0.05
    assert replayed.stats["command_error_rad"] < 0.01
    # the weight shift onto the stance foot (the first 1.2 s) is replayed without a fall
    assert replayed.result.up[0, : int(1.2 * HZ)].all()


@pytest.mark.xfail(
    strict=True,
    reason="open loop, the replay falls at the first single support: the step generator balances"
    " on one foot only through its 200 Hz feedback, and a replay error of 0.001 rad is enough to"
    " tip it over (README, Shaping; docs/shaping.md)",
)
def test_replayed_actions_keep_atlas_up(replayed):
    assert replayed.result.up[0, -1]


def test_a_saved_set_loads_back_only_for_its_config(tmp_path, replayed):
    cfg = replayed.low.config
    demos = demo_set.DemoSet(
        codes=np.asarray(replayed.conversion.codes, np.uint32),
        goals=np.asarray(replayed.rec.goals, np.float32),
        keys=np.asarray(replayed.rec.keys, np.uint32),
        high_actions=np.asarray(replayed.rec.high_actions, np.int32),
        generator_fell=np.asarray(replayed.rec.fell),
        tracking=replayed.stats,
        made_for=demo_set.made_for(dataclasses.replace(cfg, shaping=_one_demo(cfg))),
    )
    path = tmp_path / "demos.npz"
    demo_set.save(path, demos)
    back = demo_set.load(path, dataclasses.replace(cfg, shaping=_one_demo(cfg)))
    np.testing.assert_array_equal(back.codes, demos.codes)
    assert back.tracking == demos.tracking
    other = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, control_hz=2.0))
    other = dataclasses.replace(other, shaping=_one_demo(cfg))
    from mjxwalk.cli import UserError

    with pytest.raises(UserError, match=r"was made for control_hz 100\.0, but the config has 2\.0"):
        demo_set.load(path, other)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="cannot be read"):
        demo_set.load(tmp_path / "bad.npz", cfg)
    with pytest.raises(UserError, match="does not exist"):
        demo_set.load(tmp_path / "none.npz", cfg)


def _one_demo(cfg):
    return dataclasses.replace(cfg.shaping, demos=1, demo_actions=ACTIONS)
