"""Every env satisfies the declared interface (``mjxwalk.env.base.Env``): the package's, through
the phase registry, and the toy ``PointEnv`` of the tests. Shapes only, by ``jax.eval_shape``:
nothing compiles. (``step_traced``'s trace is checked where the video uses it: test_evaluate.)"""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjxwalk.env
from mjxwalk import config as config_lib
from mjxwalk import phases
from mjxwalk.env import base

from .conftest import REPO, TINY_CONFIG
from .testing_envs import PointEnv

TINY_HIGH = REPO / "tests" / "data" / "tiny_high.yaml"
CONFIGS = {
    "low_level": (TINY_CONFIG, []),
    "high_level": (TINY_HIGH, []),
    "mixed_level": (TINY_HIGH, ["phase=mixed_level"]),
}


def test_every_env_class_in_the_package_is_registered_for_a_phase():
    found = set()
    for module in pkgutil.iter_modules(mjxwalk.env.__path__, "mjxwalk.env."):
        for _, cls in inspect.getmembers(importlib.import_module(module.name), inspect.isclass):
            defined_here = cls.__module__ == module.name and cls is not base.Env
            if defined_here and hasattr(cls, "reset") and hasattr(cls, "step"):
                found.add(cls)
    assert found == {phase.env for phase in phases.PHASES.values()}
    assert set(phases.PHASES) == set(config_lib.PHASES)


@pytest.fixture(scope="module", params=[*CONFIGS, "point"])
def env_and_config(request, mj_model, mjx_model):
    if request.param == "point":
        cfg = config_lib.load(TINY_HIGH)
        return PointEnv(cfg), cfg
    path, overrides = CONFIGS[request.param]
    cfg = config_lib.load(path, overrides)
    return phases.make_env(cfg, mj_model, mjx_model), cfg


def test_the_env_satisfies_the_interface(env_and_config):
    env, cfg = env_and_config
    assert isinstance(env, base.Env)
    assert isinstance(env.substeps, int) and env.substeps >= 1
    assert env.period > 0 and isinstance(env.max_steps, int) and env.max_steps >= 1
    assert isinstance(env.observation_clip, float) and env.observation_clip > 0
    n = env.observation_size
    assert isinstance(n, int)
    scale = env.observation_scale()
    assert scale.shape == (n,) and scale.dtype == np.float32 and np.all(scale > 0)

    key = jax.random.PRNGKey(0)
    start = jax.eval_shape(env.reset, key)
    action = jnp.zeros((), phases.action_space(cfg).dtype)
    after = jax.eval_shape(env.step, start, action)
    with pytest.raises(ValueError, match="must divide"):
        env.step_traced(start, action, env.substeps + 1)
    for state in (start, after):
        assert isinstance(state, base.TransitionCore) and type(state) is type(start)
        assert isinstance(state.info, base.EpisodeInfo)
        assert state.obs.shape == state.final_obs.shape == (n,)
        assert state.obs.dtype == jnp.float32
        for name in ("reward", "terminal", "truncated", "invalid", "steps", "episode_return"):
            assert getattr(state, name).shape == (), name
        assert state.terminal.dtype == state.truncated.dtype == state.invalid.dtype == jnp.bool_
        assert set(env.reward_metrics) <= set(state.metrics)
    assert jax.tree.structure(after) == jax.tree.structure(start)
    assert jax.eval_shape(env.dangerous, start, action).dtype == jnp.bool_
    assert jax.eval_shape(env.allowed, start).dtype == jnp.bool_
