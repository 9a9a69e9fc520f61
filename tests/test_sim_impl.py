"""``sim.impl``: MJX-JAX by default, MJX-Warp only where warp-lang and an NVIDIA GPU are, and a
one-line error (exit 2, nothing written) everywhere else."""

from __future__ import annotations

import re

import jax
import jax.extend
import pytest
import yaml
from mujoco import mjx

from mjxwalk import config as config_lib
from mjxwalk import sim, sim_impl
from mjxwalk.cli import run_main

from .cli_checks import file_tree
from .conftest import REPO, TINY_CONFIG

WARP_MISSING = (
    "mjxwalk.train: error: config.sim.impl is 'warp', but warp-lang is not installed"
    ' (pip install "mujoco-mjx[warp]")'
)


def test_every_shipped_config_and_an_old_run_folder_use_mjx_jax():
    for path in sorted((REPO / "configs").glob("*.yaml")):
        assert config_lib.load(path).sim.impl == "jax", path
    # a run folder saved before the key existed has no sim.impl: it reads as "jax"
    saved = yaml.safe_load((REPO / "tests" / "data" / "ckpt_0d0c3c6" / "config.yaml").read_text())
    assert "impl" not in saved["sim"]
    assert config_lib.from_dict(saved).sim.impl == "jax"
    assert config_lib.to_dict(config_lib.load(TINY_CONFIG))["sim"]["impl"] == "jax"


def test_an_unknown_impl_names_the_key():
    with pytest.raises(
        config_lib.ConfigError,
        match=re.escape("config.sim.impl must be one of ['jax', 'warp'], got 'cuda'"),
    ):
        config_lib.load(TINY_CONFIG, ["sim.impl=cuda"])


def _train_error(tmp_path, monkeypatch, capsys, *overrides) -> str:
    """``mjxwalk.train`` on the tiny config with ``overrides``: its one stderr line, after
    checking exit 2 and that nothing was written."""
    from mjxwalk import train

    monkeypatch.chdir(tmp_path)
    argv = ["--config", str(TINY_CONFIG), "--run-dir", str(tmp_path / "run")]
    argv += [a for o in overrides for a in ("--set", o)]
    before = file_tree(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: train.main(argv), "mjxwalk.train")
    err = capsys.readouterr().err
    assert caught.value.code == 2, err
    assert file_tree(tmp_path) == before
    assert len(err.splitlines()) == 1, err
    return err.splitlines()[0]


def test_warp_without_warp_lang_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sim_impl, "warp_installed", lambda: False)
    assert _train_error(tmp_path, monkeypatch, capsys, "sim.impl=warp") == WARP_MISSING


@pytest.mark.skipif(jax.default_backend() != "cpu", reason="the CPU's refusal")
def test_warp_on_a_cpu_is_one_line_exit_2_even_with_warp_lang(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sim_impl, "warp_installed", lambda: True)
    kind = jax.devices()[0].device_kind
    assert _train_error(tmp_path, monkeypatch, capsys, "sim.impl=warp") == (
        "mjxwalk.train: error: config.sim.impl is 'warp', which needs an NVIDIA GPU, but JAX's"
        f" default device is cpu ({kind}); use 'jax' there"
    )


def test_this_machines_answer_matches_mjx(monkeypatch):
    """Unpatched, the check says what MJX itself found: warp-lang missing, or no CUDA device."""
    from mujoco.mjx import warp as mjx_warp

    assert sim_impl.warp_installed() is bool(mjx_warp.WARP_INSTALLED)
    cuda = "cuda" in jax.extend.backend.backends() and jax.default_backend() == "gpu"
    assert sim_impl.cuda_device() is cuda
    sim_impl.check("jax")  # never refused
    if not (mjx_warp.WARP_INSTALLED and sim_impl.cuda_device()):
        with pytest.raises(config_lib.ConfigError, match=r"^config\.sim\.impl is 'warp', "):
            sim_impl.check("warp")


def test_the_atlas_envs_refuse_warp_in_one_line(monkeypatch):
    """Past the machine checks (as on a GPU with warp-lang), the envs still refuse it: their
    foot sensing reads MJX-JAX's contact slots. The refusal comes before any model is built."""
    from mjxwalk.env.low_level import LowLevelEnv

    monkeypatch.setattr(sim_impl, "check", lambda impl: None)
    cfg = config_lib.resolve(config_lib.load(TINY_CONFIG, ["sim.impl=warp"]), "cpu")
    with pytest.raises(config_lib.ConfigError) as caught:
        LowLevelEnv(cfg)
    assert str(caught.value) == (
        "config.sim.impl is 'warp', but the Atlas envs run only on 'jax': their foot sensing"
        " reads MJX-JAX's fixed contact slots (benchmarks/physics.py --impl warp measures"
        " MJX-Warp's physics)"
    )


def test_mjx_jax_models_start_from_the_traced_blank_state(mj_model):
    from mjxwalk import atlas

    _, mjx_model = atlas.load_mjx_model()
    assert mjx_model.impl == mjx.Impl.JAX
    assert sim.blank_data(mj_model, mjx_model, batch=8) is None


def test_the_physics_benchmark_sets_warp_rows_beside_jax_rows():
    from benchmarks import physics

    assert physics.impl_of("full", "jax") == "jax"
    assert physics.impl_of("full+warp", "jax") == "warp"
    assert physics.impl_of("feet+i2+warp+jax", "warp") == "jax"  # the last one counts
    assert physics.impl_of("full+fixed", "warp") == "warp"
    args = physics.parse_args(["--variants", "full,full+warp", "--no-humanoid"])
    jobs = physics.jobs_for(args)
    assert [(j.label, j.impl) for j in jobs[:2]] == [
        ("atlas/full", "jax"),
        ("atlas/full+warp", "warp"),
    ]
    # a warp row's model is the same host model as its jax twin: the modifier changes no field
    assert jobs[0].mj_model.nv == jobs[1].mj_model.nv == 36
    assert jobs[0].mj_model.opt.iterations == jobs[1].mj_model.opt.iterations
    with pytest.raises(SystemExit):
        physics.parse_args(["--variants", "full+fixed+warp"])
