"""The bad inputs of issue 34, one case per row of its table, and the flags and keys of their kinds.

Each case runs a command in this process (``run_main``, as ``tests/test_bad_inputs.py`` does) and
checks exit 2, exactly one line on stderr naming the problem, no traceback, and that the test's
folder (also the working directory) is as it was: nothing made, nothing changed. None of them
gets as far as building an env.
"""

from __future__ import annotations

import argparse
import ast
import os

import pytest

from mjxwalk import cli
from mjxwalk.config.schema import SEED_RANGE

from .cli_checks import file_tree, run_cli
from .conftest import REPO, TINY_CONFIG

TINY_TEXT = TINY_CONFIG.read_text()


def _loop(tmp_path):
    """``a``: a symbolic link to itself."""
    (tmp_path / "a").symlink_to("a")
    return tmp_path / "a"


def _dangling(tmp_path):
    """``gone``: a symbolic link to nothing."""
    (tmp_path / "gone").symlink_to(tmp_path / "nowhere")
    return tmp_path / "gone"


def _a_run(tmp_path):
    """A run folder with its config.yaml (no checkpoint)."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(TINY_TEXT)
    return run


def _train(*overrides):
    return lambda t: ["--config", str(TINY_CONFIG), "--run-dir", str(t / "new"), *overrides]


def _sets(*assignments):
    return _train(*[a for s in assignments for a in ("--set", s)])


def _evaluate(*flags):
    return lambda t: ["--run-dir", str(_a_run(t)), *[f.format(tmp=t) for f in flags]]


# (id, command, argv builder (gets the test folder), message after "mjxwalk.<cmd>: error: ";
# {tmp} stands for the test folder)
CASES = [
    # --run-dir a/run where a is a symbolic link loop, and the other paths of that kind
    (
        "run-dir-through-a-loop",
        "train",
        lambda t: ["--config", str(TINY_CONFIG), "--run-dir", str(_loop(t) / "run")],
        "cannot write to the folder {tmp}/a/run: {tmp}/a is a symbolic link loop",
    ),
    (
        "run-dir-a-loop",
        "train",
        lambda t: ["--config", str(TINY_CONFIG), "--run-dir", str(_loop(t))],
        "cannot write to the folder {tmp}/a: {tmp}/a is a symbolic link loop",
    ),
    (
        "run-dir-through-a-dangling-link",
        "train",
        lambda t: ["--config", str(TINY_CONFIG), "--run-dir", str(_dangling(t) / "run")],
        "cannot write to the folder {tmp}/gone/run: {tmp}/gone is a symbolic link to"
        " {tmp}/nowhere, which does not exist",
    ),
    (
        "resume-through-a-loop",
        "train",
        lambda t: ["--resume", "--run-dir", str(_loop(t) / "run")],
        "cannot resume {tmp}/a/run: {tmp}/a is a symbolic link loop",
    ),
    (
        "config-through-a-loop",
        "train",
        lambda t: ["--config", str(_loop(t) / "c.yaml"), "--run-dir", str(t / "new")],
        "config {tmp}/a/c.yaml: {tmp}/a is a symbolic link loop",
    ),
    (
        "evaluate-run-dir-through-a-loop",
        "evaluate",
        lambda t: ["--run-dir", str(_loop(t) / "run")],
        "run folder {tmp}/a/run: {tmp}/a is a symbolic link loop",
    ),
    (
        "evaluate-json-through-a-loop",
        "evaluate",
        lambda t: ["--run-dir", str(_a_run(t)), "--json", str(_loop(t) / "e.json")],
        "--json {tmp}/a/e.json: {tmp}/a is a symbolic link loop",
    ),
    (
        "evaluate-plots-through-a-loop",
        "evaluate",
        lambda t: ["--run-dir", str(_a_run(t)), "--plots", str(_loop(t) / "p")],
        "--plots {tmp}/a/p: {tmp}/a is a symbolic link loop",
    ),
    (
        "demos-out-through-a-loop",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--out", str(_loop(t) / "d.npz")],
        "--out {tmp}/a/d.npz: {tmp}/a is a symbolic link loop",
    ),
    (
        "demos-json-through-a-loop",
        "demos",
        lambda t: [
            "--config",
            str(TINY_CONFIG),
            "--out",
            str(t / "d.npz"),
            "--json",
            str(_loop(t) / "t.json"),
        ],  # fmt: skip
        "--json {tmp}/a/t.json: {tmp}/a is a symbolic link loop",
    ),
    # evaluate --seed 99999999999999999999 and -1: every seed flag takes [0, 2**32)
    (
        "seed-huge",
        "evaluate",
        _evaluate("--seed", "99999999999999999999"),
        f"argument --seed: must be an integer in {SEED_RANGE}, got 99999999999999999999"
        " (see --help)",
    ),
    (
        "seed-negative",
        "evaluate",
        _evaluate("--seed", "-1"),
        f"argument --seed: must be an integer in {SEED_RANGE}, got -1 (see --help)",
    ),
    (
        "seed-2**32",
        "evaluate",
        _evaluate("--seed", str(2**32)),
        f"argument --seed: must be an integer in {SEED_RANGE}, got 4294967296 (see --help)",
    ),
    (
        "seed-a-word",
        "evaluate",
        _evaluate("--seed", "x"),
        f"argument --seed: must be an integer in {SEED_RANGE}, got 'x' (see --help)",
    ),
    (
        "train-seed-negative",
        "train",
        _sets("seed=-1"),
        f"config.seed must be in {SEED_RANGE}, got -1",
    ),
    # --goal-distance nan or -5: metres, not seconds
    (
        "goal-distance-nan",
        "evaluate",
        _evaluate("--goal-distance", "nan"),
        "argument --goal-distance: must be a positive number of metres, got nan (see --help)",
    ),
    (
        "goal-distance-negative",
        "evaluate",
        _evaluate("--goal-distance", "-5"),
        "argument --goal-distance: must be a positive number of metres, got -5 (see --help)",
    ),
    (
        "goal-distance-too-far",
        "evaluate",
        _evaluate("--goal-distance", "5000"),
        "--goal-distance 5000 m is beyond the 1000 m that env.goal_distance allows",
    ),
    (
        "goal-sight-zero",
        "evaluate",
        _evaluate("--goal-sight", "0"),
        "argument --goal-sight: must be a positive number of metres, got 0 (see --help)",
    ),
    (
        "goal-sight-within-the-goal-radius",
        "evaluate",
        _evaluate("--goal-sight", "0.25"),
        "--goal-sight 0.25 m must exceed the run's goal radius (0.5 m)",
    ),
    (
        "max-seconds-inf",
        "evaluate",
        _evaluate("--max-seconds", "inf"),
        "argument --max-seconds: must be a positive number of seconds, got inf (see --help)",
    ),
    (
        "episodes-a-word",
        "evaluate",
        _evaluate("--episodes", "ten"),
        "argument --episodes: must be a whole number, got 'ten' (see --help)",
    ),
    # --config /dev/null: it exists, it is not a regular file
    (
        "config-dev-null",
        "train",
        lambda t: ["--config", os.devnull, "--run-dir", str(t / "new")],
        f"config {os.devnull} is not a regular file: it is a character device",
    ),
    (
        "demos-config-dev-null",
        "demos",
        lambda t: ["--config", os.devnull, "--out", str(t / "d.npz")],
        f"config {os.devnull} is not a regular file: it is a character device",
    ),
    (
        "demo-file-dev-null",
        "train",
        _sets("shaping.enabled=true", f"shaping.demo_file={os.devnull}"),
        f"config.shaping.demo_file {os.devnull} is not a regular file: it is a character device",
    ),
    # train.minibatch > train.replay_capacity, and the other keys that cannot go together
    (
        "minibatch-over-capacity",
        "train",
        _sets("train.minibatch=2048", "train.replay_capacity=1024"),
        "config.train.minibatch (2048 transitions) must not exceed replay_capacity (1024"
        " transitions)",
    ),
    (
        "min-replay-over-capacity",
        "train",
        _sets("train.min_replay=100"),
        "config.train.min_replay (100 transitions) must not exceed replay_capacity (64"
        " transitions)",
    ),
    (
        "double-q-without-a-target-network",
        "train",
        _sets("agent.double_q=true"),
        "config.agent.double_q needs agent.target_refresh above 0 (a target network)",
    ),
    # env.num_envs: 3.5, and the other keys that take a count or auto
    (
        "num-envs-3.5",
        "train",
        _sets("env.num_envs=3.5"),
        "config.env.num_envs must be a positive integer or 'auto', got 3.5",
    ),
    (
        "num-envs-a-word",
        "train",
        _sets("env.num_envs=many"),
        "config.env.num_envs must be a positive integer or 'auto', got 'many'",
    ),
    (
        "devices-true",
        "train",
        _sets("train.devices=true"),
        "config.train.devices must be a positive integer or 'auto', got True",
    ),
    (
        "replay-groups-0",
        "train",
        _sets("train.replay_groups=0"),
        "config.train.replay_groups must be a positive integer or 'auto', got 0",
    ),
]


@pytest.mark.parametrize(
    ("command", "make_argv", "message"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_bad_input_is_one_line_exit_2_and_leaves_nothing(
    tmp_path, monkeypatch, capsys, caplog, command, make_argv, message
):
    monkeypatch.chdir(tmp_path)  # a default runs/ folder would be made here
    argv = make_argv(tmp_path)
    before = file_tree(tmp_path)
    assert run_cli(command, argv, capsys, caplog) == message.format(tmp=tmp_path)
    assert file_tree(tmp_path) == before


def test_a_bad_process_count_in_the_environment_is_one_line(tmp_path, monkeypatch, capsys, caplog):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MJXWALK_NUM_PROCESSES", "two")
    message = run_cli("train", _train()(tmp_path), capsys, caplog)
    assert message == "$MJXWALK_NUM_PROCESSES must be an integer, got 'two'"
    assert list(tmp_path.iterdir()) == []


def _commands() -> list[str]:
    """Every command in mjxwalk/, as ``python -m`` names it: the modules that call
    ``run_main(main, ...)`` (``cli.py`` defines it)."""
    names = []
    for path in sorted((REPO / "mjxwalk").rglob("*.py")):
        tree = ast.parse(path.read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)]
        if path.name != "cli.py" and any(getattr(c.func, "id", None) == "run_main" for c in calls):
            module = path.relative_to(REPO).with_suffix("").as_posix().replace("/", ".")
            names.append(module.removesuffix(".__main__"))
    return names


def test_every_seed_flag_of_every_command_takes_the_same_range_and_says_so():
    import importlib

    commands = _commands()
    assert commands == [
        "mjxwalk.baselines.evaluate_ppo",
        "mjxwalk.baselines.ppo",
        "mjxwalk.config",
        "mjxwalk.demos",
        "mjxwalk.evaluate",
        "mjxwalk.export",
        "mjxwalk.train",
    ]
    seeds = []
    for name in commands:
        module = importlib.import_module(
            name if name != "mjxwalk.config" else "mjxwalk.config.__main__"
        )
        parser = module.build_parser()
        for action in parser._actions:
            if "seed" in action.dest:
                seeds.append((name, action.option_strings))
                assert action.type is cli.seed, (name, action.option_strings)
                assert SEED_RANGE in action.help, (name, action.help)
    # the two trial commands share one --seed (cli.add_trial_flags); PPO's training takes one
    assert seeds == [
        ("mjxwalk.baselines.evaluate_ppo", ["--seed"]),
        ("mjxwalk.baselines.ppo", ["--seed"]),
        ("mjxwalk.evaluate", ["--seed"]),
    ]
    # the commands that train take config.seed, whose range --help states
    for name in ("mjxwalk.train", "mjxwalk.demos"):
        parser = importlib.import_module(name).build_parser()
        assert SEED_RANGE in parser.format_help().replace("\n", " "), name
    # the range's ends, exactly
    assert (cli.seed("0"), cli.seed(str(2**32 - 1))) == (0, 2**32 - 1)
    for text in ("-1", str(2**32), "1e3", ""):
        with pytest.raises(argparse.ArgumentTypeError, match=r"must be an integer in \[0, 2"):
            cli.seed(text)


def test_more_trials_than_memory_holds_is_refused_before_they_are_made(monkeypatch):
    from mjxwalk import memory
    from mjxwalk.errors import UserError
    from mjxwalk.evaluation import run

    monkeypatch.setattr(memory, "host_available_bytes", lambda: 8 * 2**30)
    # 67 KB an env, the low level's state on a CPU: 10**12 trials are 67 PB
    with pytest.raises(UserError) as caught:
        run.check_trials_fit(10**12, 67_000)
    assert str(caught.value) == (
        "--episodes 1000000000000 needs at least 60936.1 TiB of memory for the trials' states,"
        " but the host has 8.0 GiB available; lower --episodes"
    )
    run.check_trials_fit(100_000, 67_000)  # 6.2 GiB: fits
