"""Bad inputs end in one clear line (issue 19): the config-input rows, table-driven and in-process.

Each config case builds a config file (or ``--set`` overrides on the tiny config) and checks the
error class and the start of its message. Each train CLI case runs ``mjxwalk.train.main`` under
``run_main`` in this process and checks exit 2, exactly one line on stderr, no traceback, and that
nothing was made or changed in the test's folder (which is also the working directory, so a
default ``runs/`` folder would show). No case gets as far as building an env or training.
"""

from __future__ import annotations

import dataclasses
import os
import re
import typing

import pytest
import yaml

from mjxwalk import config as config_lib
from mjxwalk.cli import run_main
from mjxwalk.errors import ConfigError, UserError

from .cli_checks import file_tree, run_cli
from .conftest import TINY_CONFIG

TINY_TEXT = TINY_CONFIG.read_text()


def _with(section: str, line: str) -> str:
    """The tiny config with ``line`` added at the top of ``section`` (indented under it)."""
    return TINY_TEXT.replace(f"\n{section}:\n", f"\n{section}:\n  {line}\n", 1)


# (id, file text or bytes (None: the tiny config as it is), --set overrides, message start);
# {path} stands for the config file. Every one raises ConfigError.
CONFIG_CASES = [
    ("not-utf8", b"phase: low_level\nseed: \xff\xfe\n", [], "{path} is not a text YAML file"),
    ("latin-1", "seed: 0\n# caf\xe9\n".encode("latin-1"), [], "{path} is not a text YAML file"),
    ("control-chars", "seed: 0\n\x00\x01\n", [], "{path} is not a text YAML file"),
    ("empty", "", [], "{path} is an empty config"),
    ("only-comments", "# nothing here\n\n# at all\n", [], "{path} is an empty config"),
    (
        "duplicate-top",
        TINY_TEXT + "seed: 3\n",
        [],
        "{path}: key 'seed' is given twice, at lines 5 and 25",
    ),
    (
        "duplicate-nested",
        _with("agent", "learning_rate: 0.5"),
        [],
        "{path}: key 'learning_rate' is given twice, at lines 12 and 14",
    ),
    (
        "duplicate-flow",
        "phase: low_level\nenv: {num_envs: 4, num_envs: 8}\n",
        [],
        "{path}: key 'num_envs' is given twice, at lines 2 and 2",
    ),
    ("duplicate-in-set", None, ["agent={gamma: 0.1, gamma: 0.2}"], "--set agent: key 'gamma'"),
    ("seed-huge", None, ["seed=100000000000000000000000"], "config.seed must be in [0, 2**32)"),
    ("seed-2**32", None, [f"seed={2**32}"], "config.seed must be in [0, 2**32), got 4294967296"),
    ("seed-negative", None, ["seed=-1"], "config.seed must be in [0, 2**32), got -1"),
    (
        "seed-huge-in-file",
        TINY_TEXT.replace("seed: 0", "seed: 1" + "0" * 23),
        [],
        "config.seed",
    ),
    ("seed-expression", None, ["seed=10**23"], "config.seed must be int, got '10**23'"),
    ("nan", None, ["env.episode_seconds=.nan"], "config.env.episode_seconds must be finite"),
    ("inf", None, ["agent.learning_rate=.inf"], "config.agent.learning_rate must be finite"),
    ("-inf", None, ["reward.distance=-.inf"], "config.reward.distance must be finite"),
    ("NaN", None, ["gait.swing=.NaN"], "config.gait.swing must be finite"),
    ("int-beyond-float", None, ["env.goal_square=1" + "0" * 400], "config.env.goal_square must be"),
    (
        "nan-in-file",
        _with("env", "episode_seconds: .nan"),
        [],
        "config.env.episode_seconds must be",
    ),
    ("inf-in-file", _with("agent", "l2: .inf"), [], "config.agent.l2 must be finite"),
    (
        "quoted-float",
        None,
        ['agent.learning_rate="1e-4"'],
        "config.agent.learning_rate must be float",
    ),
    (
        "word-for-float",
        None,
        ["agent.learning_rate=fast"],
        "config.agent.learning_rate must be float",
    ),
    ("bad-exponent", None, ["agent.learning_rate=1e"], "config.agent.learning_rate must be float"),
]


@pytest.mark.parametrize(
    ("text", "overrides", "message"),
    [case[1:] for case in CONFIG_CASES],
    ids=[case[0] for case in CONFIG_CASES],
)
def test_bad_config_input_is_one_config_error(tmp_path, text, overrides, message):
    path = TINY_CONFIG
    if text is not None:
        path = tmp_path / "bad.yaml"
        (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    with pytest.raises(ConfigError) as caught:
        config_lib.load(path, overrides)
    got = str(caught.value)
    assert got.startswith(message.format(path=path)), got
    assert "\n" not in got


@pytest.mark.parametrize("text", ["1e-4", "1E-4", "1e6", "1.0e6", "1.5e3", ".5e3", "+2e-2"])
def test_exponent_floats_are_floats_in_set_and_in_files(tmp_path, text):
    expected = float(text)
    cfg = config_lib.load(TINY_CONFIG, [f"agent.learning_rate={text}"])
    assert cfg.agent.learning_rate == expected and isinstance(cfg.agent.learning_rate, float)
    path = tmp_path / "exp.yaml"
    path.write_text(TINY_TEXT.replace("learning_rate: 0.01", f"learning_rate: {text}"))
    assert config_lib.load(path).agent.learning_rate == expected
    # the float resolver is the config loader's own: PyYAML's safe loader is unchanged
    assert yaml.safe_load(text) == text


def test_integers_and_merge_keys_read_as_before():
    assert config_lib.parse_yaml("a: 12\nb: 0x1f\nc: 1.5\nd: 1.5e-3") == {
        "a": 12,
        "b": 31,
        "c": 1.5,
        "d": 1.5e-3,
    }
    merged = config_lib.parse_yaml("base: &b {x: 1, y: 2}\nrun:\n  <<: *b\n  x: 3\n")
    assert merged["run"] == {"x": 3, "y": 2}


def _float_keys():
    for section in dataclasses.fields(config_lib.Config):
        hints = typing.get_type_hints(config_lib.Config)
        if not dataclasses.is_dataclass(hints[section.name]):
            continue
        inner = typing.get_type_hints(hints[section.name])
        for field in dataclasses.fields(hints[section.name]):
            if inner[field.name] is float:
                yield f"{section.name}.{field.name}"


FLOAT_KEYS = list(_float_keys())


def test_every_float_key_refuses_nan_and_infinity():
    assert len(FLOAT_KEYS) > 40 and "agent.learning_rate" in FLOAT_KEYS
    for key in FLOAT_KEYS:
        for value in (".nan", ".inf", "-.inf"):
            with pytest.raises(ConfigError, match=rf"^config\.{key} must be finite, got"):
                config_lib.load(TINY_CONFIG, [f"{key}={value}"])


def test_from_dict_checks_finite_floats_and_the_seed():
    with pytest.raises(ConfigError, match=r"^config\.sim\.joint_noise must be finite"):
        config_lib.from_dict({"sim": {"joint_noise": float("nan")}})
    with pytest.raises(ConfigError, match=r"^config\.seed must be in \[0, 2\*\*32\)"):
        config_lib.from_dict({"seed": 10**23})
    assert config_lib.from_dict({"seed": 2**32 - 1}).seed == 2**32 - 1


# --- the train CLI ------------------------------------------------------------------------------


def _bad_file(name: str, content: str | bytes):
    def make(tmp_path):
        path = tmp_path / name
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
        return ["--config", str(path)]

    return make


def _tiny(*overrides: str):
    def make(tmp_path):
        return ["--config", str(TINY_CONFIG), *[a for o in overrides for a in ("--set", o)]]

    return make


def _a_run_folder(*flags: str):
    """An existing run folder (a config.yaml in it) and ``flags``."""

    def make(tmp_path):
        run = tmp_path / "old-run"
        run.mkdir()
        (run / "config.yaml").write_text(TINY_TEXT)
        return ["--config", str(TINY_CONFIG), "--run-dir", str(run), *flags]

    return make


def _resume_saved(text: str):
    """``--resume`` of a run folder whose config.yaml is ``text``."""

    def make(tmp_path):
        run = tmp_path / "saved-run"
        run.mkdir()
        (run / "config.yaml").write_text(text)
        return ["--resume", "--run-dir", str(run)]

    return make


def _a_folder_as_config(tmp_path):
    (tmp_path / "configs-dir").mkdir()
    return ["--config", str(tmp_path / "configs-dir")]


# (id, argv builder (gets the test folder), message start after "mjxwalk.train: error: ")
CLI_CASES = [
    ("resume+overwrite", _a_run_folder("--resume", "--overwrite"), "--resume and --overwrite"),
    ("overwrite+resume", _a_run_folder("--overwrite", "--resume"), "--resume and --overwrite"),
    ("not-utf8", _bad_file("bad.yaml", b"seed: \xff\n"), "{tmp}/bad.yaml is not a text YAML"),
    ("empty", _bad_file("empty.yaml", ""), "{tmp}/empty.yaml is an empty config"),
    ("comments", _bad_file("c.yaml", "# only\n"), "{tmp}/c.yaml is an empty config"),
    ("duplicate", _bad_file("d.yaml", "seed: 1\nseed: 2\n"), "{tmp}/d.yaml: key 'seed' is given"),
    ("folder-as-config", _a_folder_as_config, "config {tmp}/configs-dir is a folder"),
    ("seed-huge", _tiny("seed=100000000000000000000000"), "config.seed must be in [0, 2**32)"),
    ("nan", _tiny("env.episode_seconds=.nan"), "config.env.episode_seconds must be finite"),
    ("inf", _tiny("agent.learning_rate=.inf"), "config.agent.learning_rate must be finite"),
    (
        "resume-nan-saved",
        _resume_saved(_with("env", "episode_seconds: .nan")),
        "config.env.episode_seconds must be finite",
    ),
    (
        "resume-duplicate-saved",
        _resume_saved(TINY_TEXT + "seed: 3\n"),
        "{tmp}/saved-run/config.yaml: key 'seed' is given twice, at lines 5 and 25",
    ),
    (
        "missing-demo-file",
        _tiny("shaping.enabled=true", "shaping.demo_file=no/such/demos.npz"),
        "config.shaping.demo_file: demonstration file no/such/demos.npz does not exist",
    ),
    # these five ran as subprocesses in test_config_and_cli (about 9 s each on the CI CPU); the
    # whole message is checked, as it was there
    (
        "no-config-file",
        lambda tmp: ["--config", "no/such.yaml"],
        "config file not found: no/such.yaml",
    ),
    ("num-envs", _tiny("env.num_envs=-2"), "config.env.num_envs must be a positive integer"),
    (
        "unknown-key",
        _tiny("agent.widths=3"),
        "unknown key config.agent.widths (known: acting_refresh, activation, double_q, gamma,"
        " grad_clip, hidden, l1, l2, layer_norm, learning_rate, n_step, optimizer,"
        " target_refresh, value)",
    ),
    ("int-as-word", _tiny("train.minibatch=big"), "config.train.minibatch must be int, got 'big'"),
    (
        "negative-rate",
        _tiny("agent.learning_rate=-1"),
        "config.agent.learning_rate must be > 0, got -1.0",
    ),
    ("resume-nothing", lambda tmp: ["--resume"], "cannot resume {tmp}/run: no such folder"),
    (
        "minutes-zero",
        lambda tmp: ["--config", str(TINY_CONFIG), "--minutes", "0"],
        "argument --minutes: must be a positive number of minutes, got 0",
    ),
    (
        "minutes-nan",
        lambda tmp: ["--config", str(TINY_CONFIG), "--minutes", "nan"],
        "argument --minutes: must be a positive number of minutes, got nan",
    ),
]


@pytest.mark.parametrize(
    ("make_argv", "message"),
    [case[1:] for case in CLI_CASES],
    ids=[case[0] for case in CLI_CASES],
)
def test_train_cli_bad_input_is_one_line_exit_2_and_leaves_nothing(
    tmp_path, monkeypatch, capsys, make_argv, message
):
    from mjxwalk import train

    monkeypatch.chdir(tmp_path)  # a default runs/ folder would be made here
    argv = make_argv(tmp_path)
    if "--run-dir" not in argv:
        argv += ["--run-dir", str(tmp_path / "run")]
    before = file_tree(tmp_path)
    capsys.readouterr()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: train.main(argv), "mjxwalk.train")
    err = capsys.readouterr().err
    assert caught.value.code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mjxwalk.train: error: " + message.format(tmp=tmp_path)), err
    assert "Traceback" not in err
    assert file_tree(tmp_path) == before


def test_resume_with_overwrite_is_refused_by_the_argument_checks():
    from mjxwalk import train

    with pytest.raises(UserError, match="^--resume and --overwrite exclude each other"):
        train.parse_args(["--resume", "--overwrite", "--run-dir", "x"])
    assert train.parse_args(["--resume", "--run-dir", "x"]).resume


# --- every CLI: flags, paths, permissions, memory ----------------------------------------------
#
# The cases below run train, evaluate and demos in this process, like the train cases above
# (damaged checkpoints: tests/test_bad_checkpoints.py).


def _make_file(tmp_path, name="a-file"):
    (tmp_path / name).write_text("not a folder\n")
    return tmp_path / name


def _evaluate_argv(*extra):
    """Builds evaluate's argv; ``{tmp}`` in ``extra`` is the test folder, ``{file}`` a file."""

    def make(tmp_path):
        file = _make_file(tmp_path)
        (tmp_path / "a-folder").mkdir()
        return [a.format(tmp=tmp_path, file=file) for a in extra]

    return make


# (id, CLI, argv builder, message start after "mjxwalk.<cli>: error: "; {tmp} the test folder)
MORE_CASES = [
    ("train-unknown-flag", "train", lambda t: ["--bogus"], "unrecognized arguments: --bogus"),
    (
        "train-flag-typo",
        "train",
        lambda t: ["--config", str(TINY_CONFIG), "--run_dir", "x"],
        "unrecognized arguments: --run_dir x (see --help)",
    ),
    ("train-no-config", "train", lambda t: [], "--config is required"),
    (
        "train-parent-is-a-file",
        "train",
        lambda t: ["--config", str(TINY_CONFIG), "--run-dir", str(_make_file(t) / "run")],
        "cannot write to the folder {tmp}/a-file/run: {tmp}/a-file is a file",
    ),
    (
        "train-resume-a-file",
        "train",
        lambda t: ["--resume", "--run-dir", str(_make_file(t))],
        "cannot resume {tmp}/a-file: it is a file, not a run folder",
    ),
    (
        "evaluate-unknown-flag",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--bogus"),
        "unrecognized arguments: --bogus (see --help)",
    ),
    (
        "evaluate-no-run-dir",
        "evaluate",
        lambda t: [],
        "the following arguments are required: --run-dir",
    ),
    (
        "evaluate-run-dir-a-file",
        "evaluate",
        _evaluate_argv("--run-dir", "{file}"),
        "run folder {tmp}/a-file is a file, not a folder",
    ),
    (
        "evaluate-missing-run-dir",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}/nowhere"),
        "run folder {tmp}/nowhere not found",
    ),
    (
        "evaluate-not-a-run-dir",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}/a-folder"),
        "{tmp}/a-folder is not a run folder: it has no config.yaml",
    ),
    (
        "evaluate-json-a-folder",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--json", "{tmp}/a-folder"),
        "--json {tmp}/a-folder is a folder; give a file name",
    ),
    (
        "evaluate-json-under-a-file",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--json", "{file}/e.json"),
        "--json {tmp}/a-file/e.json: {tmp}/a-file is a file, not a folder",
    ),
    (
        "evaluate-plots-a-file",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--plots", "{file}"),
        "--plots {tmp}/a-file is a file; give a folder (made when missing)",
    ),
    (
        "evaluate-plots-under-a-file",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--plots", "{file}/plots"),
        "--plots {tmp}/a-file/plots: {tmp}/a-file is a file, not a folder",
    ),
    (
        "evaluate-video-a-folder",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--video", "{tmp}/a-folder"),
        "--video {tmp}/a-folder is a folder; give a file name",
    ),
    (
        "evaluate-video-trial-out-of-range",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--episodes", "2", "--video-trial", "2"),
        "--video-trial 2 is out of range: there are 2 trials (0 to 1)",
    ),
    (
        "evaluate-bad-episodes",
        "evaluate",
        _evaluate_argv("--run-dir", "{tmp}", "--episodes", "0"),
        "argument --episodes: must be >= 1, got 0",
    ),
    (
        "demos-unknown-flag",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--out", "d.npz", "--bogus"],
        "unrecognized arguments: --bogus (see --help)",
    ),
    (
        "demos-no-out",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG)],
        "the following arguments are required: --out",
    ),
    (
        "demos-out-not-npz",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--out", str(t / "d.txt")],
        "--out must end in .npz, got {tmp}/d.txt",
    ),
    (
        "demos-out-exists",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--out", str(_make_file(t, "d.npz"))],
        "{tmp}/d.npz exists; pass --overwrite to replace it",
    ),
    (
        "demos-out-folder-missing",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--out", str(t / "no" / "d.npz")],
        "the folder of --out ({tmp}/no) does not exist",
    ),
    (
        "demos-config-a-folder",
        "demos",
        lambda t: ["--config", str(t), "--out", str(t / "d.npz")],
        "config {tmp} is a folder, not a YAML file",
    ),
    (
        "demos-high-level",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--set", "phase=high_level", "--out", "d.npz"],
        f"demonstrations are low-level actions; {TINY_CONFIG} is high_level",
    ),
    (
        "demos-nan",
        "demos",
        lambda t: ["--config", str(TINY_CONFIG), "--set", "gait.swing=.nan", "--out", "d.npz"],
        "config.gait.swing must be finite",
    ),
]


@pytest.mark.parametrize(
    ("command", "make_argv", "message"),
    [case[1:] for case in MORE_CASES],
    ids=[case[0] for case in MORE_CASES],
)
def test_cli_bad_input_is_one_line_exit_2_and_leaves_nothing(
    tmp_path, monkeypatch, capsys, caplog, command, make_argv, message
):
    monkeypatch.chdir(tmp_path)  # a default runs/ folder would be made here
    argv = make_argv(tmp_path)
    before = file_tree(tmp_path)
    got = run_cli(command, argv, capsys, caplog)
    assert got.startswith(message.format(tmp=tmp_path)), got
    assert file_tree(tmp_path) == before


def _read_only(*paths):
    """A stand-in for ``rundir._writable`` that says ``paths`` are read-only: tests run as root,
    whom the kernel lets write anywhere, so a chmod alone would not show the refusal."""
    from mjxwalk import rundir

    real = rundir._writable
    refused = {str(p) for p in paths}
    return lambda path: str(path) not in refused and real(path)


def test_a_run_folder_under_a_read_only_parent_is_refused_at_once(
    tmp_path, monkeypatch, capsys, caplog
):
    from mjxwalk import rundir

    parent = tmp_path / "read-only"
    parent.mkdir()
    monkeypatch.setattr(rundir, "_writable", _read_only(parent))
    monkeypatch.chdir(tmp_path)
    before = file_tree(tmp_path)
    argv = ["--config", str(TINY_CONFIG), "--run-dir", str(parent / "runs" / "a")]
    assert run_cli("train", argv, capsys, caplog) == (
        f"cannot write to the folder {parent}/runs/a: {parent} is read-only"
    )
    assert file_tree(tmp_path) == before


@pytest.mark.parametrize("read_only", ["", "checkpoints", "metrics.jsonl"])
def test_resume_of_a_read_only_run_is_refused_at_once(
    tmp_path, monkeypatch, capsys, caplog, read_only
):
    from mjxwalk import rundir

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text(TINY_TEXT)
    (run / "metrics.jsonl").write_text("")
    monkeypatch.setattr(rundir, "_writable", _read_only(run / read_only if read_only else run))
    before = file_tree(tmp_path)
    message = run_cli("train", ["--resume", "--run-dir", str(run)], capsys, caplog)
    what = f"its {read_only}" if read_only else "it"
    assert message == f"cannot write to the folder {run}: {what} is read-only"
    assert file_tree(tmp_path) == before


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_chmod_read_only_parent_is_refused(tmp_path, monkeypatch, capsys, caplog):
    parent = tmp_path / "read-only"
    parent.mkdir()
    parent.chmod(0o555)
    try:
        argv = ["--config", str(TINY_CONFIG), "--run-dir", str(parent / "run")]
        message = run_cli("train", argv, capsys, caplog)
    finally:
        parent.chmod(0o755)
    assert message == f"cannot write to the folder {parent}/run: {parent} is read-only"


def test_a_state_too_big_for_memory_is_refused_before_any_folder(
    tmp_path, monkeypatch, capsys, caplog
):
    monkeypatch.chdir(tmp_path)
    before = file_tree(tmp_path)
    argv = ["--config", str(TINY_CONFIG), "--set", "env.num_envs=1000000000"]
    message = run_cli("train", argv + ["--run-dir", str(tmp_path / "run")], capsys, caplog)
    assert re.fullmatch(
        r"the run needs at least [\d.]+ TiB of memory for its state \(env [\d.]+ TiB, .*\), but"
        r" the host has [\d.]+ [KMGT]iB available; lower env\.num_envs or train\.replay_capacity",
        message,
    ), message
    assert file_tree(tmp_path) == before
