"""Shared fixtures: one tiny config, and compiled MJX functions built once per test session.

The JAX persistent compilation cache is switched on here and handed to every subprocess a test
starts (through the environment), so each MJX program is compiled once per machine.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

from mjxwalk import config as config_lib
from mjxwalk.jax_setup import CACHE_ENV, enable_compilation_cache

REPO = Path(__file__).resolve().parent.parent
TINY_CONFIG = REPO / "tests" / "data" / "tiny.yaml"

#: XLA's CPU code generation at optimisation level 0 for the whole suite and every subprocess a
#: test starts (they inherit the environment). Compiling the MJX programs is most of the suite's
#: time on a 2-core machine with an empty cache, and level 0 halves the env step's compile; the
#: programs then run about twice as slowly, which the tests' few envs and short horizons can
#: afford. Set before JAX starts its CPU backend, which reads XLA_FLAGS once.
TEST_XLA_FLAGS = "--xla_backend_optimization_level=0"
os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {TEST_XLA_FLAGS}".strip()

_cache = enable_compilation_cache()
os.environ[CACHE_ENV] = str(_cache)  # inherited by subprocesses
os.environ["JAX_COMPILATION_CACHE_DIR"] = str(_cache)


#: Test files that share a session fixture too costly to build twice (``runs`` trains three CLI
#: runs; ``low_env`` compiles the tiny env's reset and step): pytest-xdist runs each group on
#: one worker. Every other file is a group of its own.
SHARED_WORKER = {
    "test_evaluate.py": "runs",
    "test_trainer.py": "runs",
    "test_low_level_env.py": "runs",
    "test_config_plan.py": "runs",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group(SHARED_WORKER.get(name, name)))
    # the largest group first, so that one worker starts on it while the other takes the rest
    # file by file: otherwise it may start last and run on alone
    items.sort(key=lambda item: item.path.name not in SHARED_WORKER)


@pytest.fixture(scope="session")
def tiny_config() -> config_lib.Config:
    return config_lib.load(TINY_CONFIG)


@pytest.fixture(scope="session")
def mj_model():
    from mjxwalk import atlas

    return atlas.load_model(visual=False)


@pytest.fixture(scope="session")
def atlas_tables(mj_model):
    from mjxwalk import atlas

    return atlas.describe(mj_model)


@pytest.fixture(scope="session")
def mjx_model(mj_model):
    from mujoco import mjx

    return mjx.put_model(mj_model)


def run_python(*args: str, timeout: float = 600, env: dict | None = None):
    """Runs ``python ARGS`` from the repository root, with ``env`` over this process's
    environment; returns the CompletedProcess."""
    import subprocess

    return subprocess.run(
        [sys.executable, *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


@pytest.fixture(scope="session")
def chunked_rollout(tiny_config, mj_model, mjx_model, atlas_tables):
    """``run(model, seconds)``: the tiny config's batch rolled out in 0.5 s chunks.

    Every call reuses one compiled chunk (the model is an argument), so standing and falling share
    it. Returns the trace dict with arrays of shape (samples, batch) and the sample times (s).
    """
    import jax

    from mjxwalk import sim

    dt = mj_model.opt.timestep
    chunk = round(0.5 / dt)  # one command period, as the env steps
    every = sim.trace_interval(chunk)
    start = sim.perturbed_stand(
        mj_model,
        mjx_model,
        atlas_tables,
        jax.random.PRNGKey(tiny_config.seed),
        tiny_config.env.num_envs,
        tiny_config.sim.joint_noise,
    )

    def run(model, seconds: float):
        data, traces = start, []
        for _ in range(round(seconds / (chunk * dt))):
            data, trace = sim.rollout(
                model, data, chunk, every, atlas_tables.pelvis_body, atlas_tables.torso_body
            )
            traces.append(jax.tree.map(np.asarray, trace))
        trace = {k: np.concatenate([t[k] for t in traces]) for k in traces[0]}
        times = dt * every * np.arange(1, trace["pelvis_z"].shape[0] + 1)
        start_z = np.asarray(start.xpos[:, atlas_tables.pelvis_body, 2])
        start_up = np.asarray(start.xmat[:, atlas_tables.torso_body, 2, 2])
        return trace, times, start_z, start_up

    return run


@pytest.fixture(scope="session")
def low_env(tiny_config, mj_model, mjx_model):
    """The low-level env on the tiny config, and its reset and step jitted batched and unbatched.

    Every env test shares these four compiled programs.
    """
    import types

    import jax

    from mjxwalk.env.low_level import LowLevelEnv

    env = LowLevelEnv(tiny_config, mj_model, mjx_model)
    return types.SimpleNamespace(
        env=env,
        batch=tiny_config.env.num_envs,
        reset=jax.jit(jax.vmap(env.reset)),
        step=jax.jit(jax.vmap(env.step)),
        reset1=jax.jit(env.reset),
        step1=jax.jit(env.step),
    )


def train_cli(*args, timeout=900, env=None):
    result = run_python(
        "-m", "mjxwalk.train", "--config", str(TINY_CONFIG), *args, timeout=timeout, env=env
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return result


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    """Run A: 8 updates straight. Run B: 4 updates, then resumed to 8."""
    root = tmp_path_factory.mktemp("runs")
    a, b = root / "a", root / "b"
    out_a = train_cli("--run-dir", str(a))
    out_b1 = train_cli("--run-dir", str(b), "--set", "train.total_updates=4")
    out_b2 = run_python(
        "-m", "mjxwalk.train", "--run-dir", str(b), "--resume", "--set", "train.total_updates=8"
    )
    assert out_b2.returncode == 0, out_b2.stderr[-3000:]
    return {"a": a, "b": b, "out_a": out_a, "out_b1": out_b1, "out_b2": out_b2}
