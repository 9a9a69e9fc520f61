"""``python -m mjxwalk.export`` on the run of ``tests/data/ckpt_0d0c3c6``, the policy folder it
writes, ``mjxwalk.evaluate`` on that folder, and ``policy_folder.problems`` on broken copies.

The export holds the run's parameters bit for bit (the hash the run's own checkpoint restores
to), so the evaluation of the folder is the evaluation of the run. The evaluation here uses the
trials of ``tests/test_evaluate.py`` (4 trials, 3 s, seed 0), whose compiled program the
persistent cache may already hold.
"""

from __future__ import annotations

import json
import shutil

import pytest
import yaml

from mjxwalk import checkpoint, export, policy_folder
from mjxwalk import config as config_lib
from mjxwalk.errors import UserError

from .conftest import run_python
from .test_refactor_invariance import OLD_PARAMS_SHA256, OLD_RUN, UPDATES, params_sha256

TRIAL_ARGS = ("--episodes", "4", "--max-seconds", "3", "--seed", "0")
TRAINED = "`python -m mjxwalk.train --config tests/data/tiny.yaml` for 3 chunks"
FLAGS = ("--device", "a 2-core CPU", "--commit", "0d0c3c6", "--trained", TRAINED)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The run copied (orbax may write next to what it reads), exported, then evaluated."""
    root = tmp_path_factory.mktemp("export")
    run, out = root / "run", root / "policies" / "tiny"
    shutil.copytree(OLD_RUN, run)
    assert export.main(["--run-dir", str(run), "--out", str(out), *FLAGS]) == 0
    written = sorted(p.name for p in out.iterdir())
    problems_before = policy_folder.problems(out)
    evaluated = run_python(
        "-m",
        "mjxwalk.evaluate",
        "--run-dir",
        str(out),
        *TRIAL_ARGS,
        "--json",
        str(out / policy_folder.EVALUATION),
    )
    return {
        "run": run,
        "out": out,
        "written": written,
        "problems_before": problems_before,
        "evaluated": evaluated,
    }


def test_the_folder_holds_the_config_one_small_checkpoint_and_the_readme(exported):
    run, out = exported["run"], exported["out"]
    assert exported["written"] == ["README.md", "checkpoints", "config.yaml"]
    assert policy_folder.checkpoint_steps(out) == [UPDATES]
    # the run's config, with the keys added since 0d0c3c6 at their defaults
    saved = {
        name: yaml.safe_load((path / "config.yaml").read_text())
        for name, path in (("out", out), ("run", run))
    }
    assert config_lib.from_dict(saved["out"]) == config_lib.from_dict(saved["run"])
    assert saved["out"]["agent"]["double_q"] is False and "double_q" not in saved["run"]["agent"]
    # the run's lean checkpoint still holds the acting copy and the optimiser state
    small = policy_folder.folder_bytes(out / "checkpoints")
    assert small < policy_folder.folder_bytes(run / "checkpoints")
    assert small < policy_folder.CHECKPOINT_LIMIT_BYTES
    with checkpoint.Checkpoints(out / "checkpoints", read_only=True) as ckpts:
        stored = ckpts._manager.item_metadata(UPDATES)
    assert set(getattr(stored, "tree", stored)) == set(checkpoint.POLICY_FIELDS)
    # 3 chunks of 2 iterations of 4 envs; the chunk times are the run's own metrics.jsonl's
    lines = (run / "metrics.jsonl").read_text().splitlines()
    chunk_seconds = [json.loads(line)["chunk_seconds"] for line in lines]
    assert len(chunk_seconds) == 3
    assert (out / "README.md").read_text() == (
        "# tiny\n\n"
        f"- trained: {TRAINED}\n"
        "- on: a 2-core CPU\n"
        f"- for: 12 updates, 24 env steps, {sum(chunk_seconds):.0f} s of training"
        " (compiles apart)\n"
        "- commit: 0d0c3c6\n"
    )
    path = out / policy_folder.EVALUATION
    assert exported["problems_before"] == [
        f"evaluation.json is missing (python -m mjxwalk.evaluate --run-dir {out}"
        f" --json {path} writes it)"
    ]


def test_the_folder_holds_the_runs_parameters_bit_for_bit(exported):
    with checkpoint.Checkpoints(exported["out"] / "checkpoints", read_only=True) as ckpts:
        policy = checkpoint.read_policy(ckpts, UPDATES)
    assert int(policy["updates"]) == UPDATES
    assert params_sha256(policy["params"]) == OLD_PARAMS_SHA256


def test_evaluate_runs_the_folder_and_completes_it(exported):
    out, result = exported["out"], exported["evaluated"]
    assert result.returncode == 0, result.stderr[-3000:]
    assert f"mjxwalk.evaluate: run {out}, checkpoint 12 (12 updates)" in result.stdout
    report = policy_folder.load_evaluation(out)
    assert (report["checkpoint"], report["updates"], report["episodes"]) == (12, 12, 4)
    assert [t["trial"] for t in report["trials"]] == [0, 1, 2, 3]
    assert policy_folder.problems(out) == []
    # reading wrote nothing into the folder
    assert sorted(p.name for p in out.iterdir()) == [
        "README.md",
        "checkpoints",
        "config.yaml",
        "evaluation.json",
    ]


def one_line_error(*args):
    result = run_python("-m", "mjxwalk.export", *args)
    assert result.returncode == 2, result.stderr
    assert result.stdout == ""
    (line,) = result.stderr.splitlines()
    return line


def test_export_refuses_an_existing_folder_and_leaves_it_as_it_was(exported):
    run, out = exported["run"], exported["out"]
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    line = one_line_error("--run-dir", str(run), "--out", str(out), *FLAGS)
    assert line == (
        f"mjxwalk.export: error: --out {out} already exists; export never overwrites:"
        " name a new folder"
    )
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_export_errors_before_reading_anything(tmp_path):
    out = tmp_path / "p"
    flags = ["--out", str(out), "--device", "one H100", "--commit"]
    missing = tmp_path / "nope"
    cases = {
        f"--run-dir {missing} not found": ["--run-dir", str(missing), *flags, "0d0c3c6"],
        "--commit must be a git commit (7 to 40 hex digits), got 'HEAD'": [
            "--run-dir",
            str(OLD_RUN),
            *flags,
            "HEAD",
        ],
        "the following arguments are required: --device (see --help)": [
            "--run-dir",
            str(OLD_RUN),
            "--out",
            str(out),
            "--commit",
            "0d0c3c6",
        ],
    }
    for message, args in cases.items():
        with pytest.raises(UserError) as err:
            export.main(args)
        assert str(err.value) == message
    assert not out.exists()


def test_a_missing_checkpoint_step_leaves_nothing_behind(tmp_path):
    run, out = tmp_path / "run", tmp_path / "policies" / "p"
    shutil.copytree(OLD_RUN, run)
    args = ["--run-dir", str(run), "--out", str(out), "--step", "5", *FLAGS]
    with pytest.raises(UserError, match=r"checkpoint step 5 not found in .* \(available: 12\)"):
        export.main(args)
    assert not (tmp_path / "policies").exists()


def test_training_time_and_the_readme_duration_line():
    metrics = [
        {"update": 4, "chunk_seconds": 10.0},
        {"update": 8, "chunk_seconds": 20.5},
        {"update": 12, "chunk_seconds": 100.0},
    ]
    assert export.training_seconds(metrics, 8) == 30.5
    assert export.training_seconds(metrics, 12) == 130.5
    assert export.training_seconds([{"update": 4}], 4) is None
    assert export.training_seconds([], 4) is None
    assert export.duration_line(74_884, 2_412_800, 3_600.0) == (
        "74,884 updates, 2,412,800 env steps, 60 min of training (compiles apart)"
    )
    assert export.duration_line(12, 24, 30.5) == (
        "12 updates, 24 env steps, 30 s of training (compiles apart)"
    )
    assert export.duration_line(12, 24, None) == (
        "12 updates, 24 env steps (the run's metrics.jsonl gives no training time)"
    )


def test_problems_names_what_is_wrong_with_a_policy_folder(exported, tmp_path):
    good = exported["out"]

    def broken(change) -> list[str]:
        folder = tmp_path / f"case{len(list(tmp_path.iterdir()))}"
        shutil.copytree(good, folder)
        change(folder)
        return policy_folder.problems(folder)

    assert policy_folder.problems(tmp_path / "none") == [f"{tmp_path / 'none'} is not a folder"]

    def drop_line(folder):
        readme = folder / "README.md"
        readme.write_text(readme.read_text().replace("- commit: 0d0c3c6\n", ""))

    assert broken(drop_line) == ["README.md lacks the line '- commit: ...'"]
    assert broken(lambda f: (f / "README.md").unlink()) == ["README.md is missing"]

    def second_checkpoint(folder):
        shutil.copytree(folder / "checkpoints" / "12", folder / "checkpoints" / "13")

    assert broken(second_checkpoint) == [
        "checkpoints/ must hold exactly one checkpoint, it holds 2"
    ]

    def oversize(folder):
        (folder / "checkpoints" / "12" / "extra").write_bytes(b"\0" * (6 * 2**20))

    (problem,) = broken(oversize)
    assert problem.startswith("checkpoints/ holds 6.1 MB, over the 5 MB a shipped policy may hold")

    def other_checkpoint(folder):
        path = folder / "evaluation.json"
        path.write_text(json.dumps({**json.loads(path.read_text()), "checkpoint": 11}))

    assert broken(other_checkpoint) == ["evaluation.json evaluates checkpoint 11, not 12"]
    assert broken(lambda f: (f / "evaluation.json").write_text("{")) == [
        "evaluation.json is not JSON"
    ]

    def bad_config(folder):
        path = folder / "config.yaml"
        path.write_text(path.read_text().replace("gamma: 0.5", "gamma: 2.0"))

    assert broken(bad_config) == ["config.yaml: config.agent.gamma must be in [0.0, 1.0], got 2.0"]
