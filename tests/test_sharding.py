"""One trainer over several devices and hosts (``mjxwalk.parallel``), on simulated CPU devices.

Every run is the train CLI's host loop in a subprocess of its own, with
``--xla_force_host_platform_device_count`` and the toy ``PointEnv`` (``tests.testing_envs``),
so each compiles in seconds:

* ``a4``: 4 devices, 8 updates; ``a1``: the same on 1 device;
* ``mh``: two processes of 2 devices each (``jax.distributed.initialize``, gloo), where process 1
  is pointed at a run folder of its own to show that it writes nothing;
* ``r2`` and ``r1``: ``a4``'s run folder cut back to its checkpoint 4 and resumed to 8 on 2 and on
  1 device.

Checkpoints are read back here, in this 1-device process, as evaluation does.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys

import jax
import numpy as np
import pytest
import yaml

from mjxwalk import config as config_lib
from mjxwalk import parallel, rundir
from mjxwalk import trainer as trainer_lib
from mjxwalk.checkpoint import Checkpoints, restore_state
from mjxwalk.metrics_log import read_jsonl

from .conftest import REPO, TEST_XLA_FLAGS
from .testing_envs import PointEnv, toy_config

WORKER = """
import sys
from mjxwalk import train
from mjxwalk.cli import run_main
from tests.testing_envs import PointEnv
run_main(lambda: train.main(sys.argv[1:], make_env=PointEnv), "mjxwalk.train")
"""

TOLERANCE = 1e-5


def _env(devices: int) -> dict:
    env = dict(os.environ)
    # the suite's flags (tests/conftest.py) and the simulated devices
    env["XLA_FLAGS"] = f"{TEST_XLA_FLAGS} --xla_force_host_platform_device_count={devices}"
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")])
    return env


def _start(root, devices: int, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, str(root / "worker.py"), *args]
    return subprocess.Popen(
        cmd, cwd=REPO, env=_env(devices), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _finish(proc: subprocess.Popen, timeout: float = 300) -> subprocess.CompletedProcess:
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _run(root, devices: int, *args: str) -> subprocess.CompletedProcess:
    result = _finish(_start(root, devices, *args))
    assert result.returncode == 0, result.stderr[-3000:]
    return result


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def toy_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("sharding")
    (root / "worker.py").write_text(WORKER)
    config = root / "toy.yaml"
    config.write_text(yaml.safe_dump(toy_config()))
    new = ("--config", str(config), "--run-dir")
    out = {"root": root, "config": config}
    out["a4"] = _run(root, 4, *new, str(root / "a4"))
    out["a1"] = _run(root, 4, *new, str(root / "a1"), "--set", "train.devices=1")

    port = str(_free_port())
    hosts = ("--coordinator", f"localhost:{port}", "--num-processes", "2", "--process-id")
    p0 = _start(root, 2, *new, str(root / "mh"), *hosts, "0")
    p1 = _start(root, 2, *new, str(root / "mh-process1"), *hosts, "1")
    out["mh0"], out["mh1"] = _finish(p0), _finish(p1)
    for name in ("mh0", "mh1"):
        assert out[name].returncode == 0, out[name].stderr[-3000:]

    for devices in (2, 1):
        run = root / f"r{devices}"
        shutil.copytree(root / "a4", run)
        shutil.rmtree(run / "checkpoints" / "8")
        out[f"r{devices}"] = _run(
            root, 4, "--run-dir", str(run), "--resume", "--set", f"train.devices={devices}"
        )
    return out


def _restore(run, step=None):
    """The run's checkpoint, restored unsharded on this process's one device."""
    cfg = config_lib.resolve(config_lib.from_dict(rundir.saved_config(run)), "cpu")
    trainer = trainer_lib.make_train(cfg, PointEnv(cfg))
    abstract = jax.eval_shape(trainer.init, jax.random.PRNGKey(cfg.seed))
    with Checkpoints(run / "checkpoints", read_only=True) as ckpts:
        return restore_state(ckpts, abstract, trainer, cfg, step)


def _assert_close(a, b, parts=("params", "acting_params", "replay", "env", "key", "coverage")):
    for part in parts:
        for x, y in zip(
            jax.tree.leaves(getattr(a, part)), jax.tree.leaves(getattr(b, part)), strict=True
        ):
            x, y = np.asarray(x), np.asarray(y)
            assert x.shape == y.shape and x.dtype == y.dtype, part
            if np.issubdtype(x.dtype, np.floating):
                np.testing.assert_allclose(x, y, rtol=0, atol=TOLERANCE, err_msg=part)
            else:
                np.testing.assert_array_equal(x, y, err_msg=part)
    for counter in ("updates", "iterations", "env_steps", "episodes", "skipped_updates"):
        np.testing.assert_array_equal(getattr(a, counter), getattr(b, counter), err_msg=counter)


def test_four_devices_train_like_one(toy_runs):
    assert "8 envs on 4 cpu device(s)" in toy_runs["a4"].stdout
    assert "8 envs on 1 cpu device(s)" in toy_runs["a1"].stdout
    a4, a1 = _restore(toy_runs["root"] / "a4"), _restore(toy_runs["root"] / "a1")
    assert int(a4.updates) == 8 and int(a4.replay.size) > 0
    assert trainer_lib.u64_value(a4.episodes) > 0  # episodes ended and restarted on every shard
    initial = jax.jit(_trainer(toy_runs).init)(jax.random.PRNGKey(0))
    moved = jax.tree.map(lambda x, y: bool(np.any(x != y)), a4.params, initial.params)
    assert all(jax.tree.leaves(moved))
    _assert_close(a4, a1)
    m4 = read_jsonl(toy_runs["root"] / "a4" / "metrics.jsonl")
    m1 = read_jsonl(toy_runs["root"] / "a1" / "metrics.jsonl")
    for key in ("update", "env_steps", "episodes", "chunk_updates", "dangerous_attempts"):
        assert [m[key] for m in m4] == [m[key] for m in m1], key
    np.testing.assert_allclose([m["loss"] for m in m4], [m["loss"] for m in m1], rtol=1e-4)


def _trainer(toy_runs):
    cfg = config_lib.resolve(config_lib.load(toy_runs["config"]), "cpu")
    return trainer_lib.make_train(cfg, PointEnv(cfg))


def test_two_hosts_train_like_one_host_of_four(toy_runs):
    root = toy_runs["root"]
    assert "on 4 cpu device(s) (cpu) on 2 hosts" in toy_runs["mh0"].stdout
    assert "mjxwalk.train" not in toy_runs["mh1"].stdout  # process 1 prints no progress
    # process 1 never wrote to its run folder: only process 0 writes
    assert not (root / "mh-process1").exists()
    metrics = read_jsonl(root / "mh" / "metrics.jsonl")
    assert [m["update"] for m in metrics] == [4, 8]
    _assert_close(_restore(root / "mh"), _restore(root / "a4"))


def test_checkpoint_of_four_devices_resumes_on_two_and_one(toy_runs):
    root = toy_runs["root"]
    straight = _restore(root / "a4")
    for devices in (2, 1):
        assert "resumed from checkpoint 4 (4 updates)" in toy_runs[f"r{devices}"].stdout
        assert f"8 envs on {devices} cpu device(s)" in toy_runs[f"r{devices}"].stdout
        _assert_close(_restore(root / f"r{devices}"), straight)


def test_evaluation_loads_a_four_device_checkpoint(toy_runs):
    from mjxwalk import evaluation

    run = toy_runs["root"] / "a4"
    cfg = config_lib.resolve(config_lib.from_dict(rundir.saved_config(run)), "cpu")
    policy = evaluation.load_policy(run, cfg, None, env=PointEnv(cfg))
    assert policy.updates == 8
    a1 = _restore(toy_runs["root"] / "a1")
    for x, y in zip(jax.tree.leaves(policy.params), jax.tree.leaves(a1.params), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=TOLERANCE)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            {"env": {"num_envs": 6}},
            "config.env.num_envs (6) must divide by the device count (4);"
            " change it or set train.devices",
        ),
        (
            {"train": {"minibatch": 18}},
            "config.train.minibatch (18) must divide by the device count (4);"
            " change it or set train.devices",
        ),
        (
            {"train": {"replay_groups": 2}},
            "config.train.replay_groups (2) must divide by the device count (4)",
        ),
    ],
)
def test_a_batch_that_does_not_split_is_a_one_line_config_error(overrides, message):
    cfg = config_lib.from_dict(toy_config(**overrides))
    with pytest.raises(config_lib.ConfigError) as err:
        parallel.check_divisible(cfg, 4)
    assert str(err.value) == message and "\n" not in message


def test_the_cli_refuses_a_batch_that_does_not_split_before_writing(tmp_path):
    (tmp_path / "worker.py").write_text(WORKER)
    config = tmp_path / "toy.yaml"
    config.write_text(yaml.safe_dump(toy_config()))
    run = tmp_path / "run"
    result = _finish(
        _start(
            tmp_path, 4, "--config", str(config), "--run-dir", str(run), "--set", "env.num_envs=6"
        )
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "mjxwalk.train: error: config.env.num_envs (6) must divide by the device count (4);"
        " change it or set train.devices"
    )
    assert not run.exists()


def test_replay_groups_auto_and_sample_mapping():
    """``auto`` is gcd(num_envs, minibatch, capacity); sample j comes from group j // (M / G)."""
    import jax.numpy as jnp

    from mjxwalk.agent import replay

    cfg = config_lib.from_dict(toy_config())
    assert parallel.replay_groups(cfg) == 8
    example = {"x": jnp.zeros((), jnp.int32)}
    rb = replay.init_grouped(example, capacity=12, groups=3)
    # envs 0-1 are group 0, 2-3 group 1, 4-5 group 2; env 3's row is dropped
    rows = {"x": jnp.arange(6, dtype=jnp.int32) + 100}
    rb = replay.add_grouped(rb, rows, jnp.array([True, True, True, False, True, True]))
    np.testing.assert_array_equal(rb.group_size, [2, 1, 2])
    np.testing.assert_array_equal(
        np.asarray(rb.storage["x"])[[0, 1, 4, 8, 9]], [100, 101, 102, 104, 105]
    )
    batch = replay.sample_grouped(rb, jax.random.PRNGKey(0), 6)["x"]
    assert set(np.asarray(batch[:2])) <= {100, 101}
    assert set(np.asarray(batch[2:4])) == {102}
    assert set(np.asarray(batch[4:])) <= {104, 105}
