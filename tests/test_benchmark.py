"""``benchmarks/updates_per_second.py --quick`` runs on CPU and reports every column, finite."""

from __future__ import annotations

import ast
import json
import math
import subprocess

from benchmarks.common import git_commit

from .conftest import REPO, TINY_CONFIG, run_python

COLUMNS = (
    "bare physics steps/s",
    "env steps/s",
    "env / bare",
    "training env steps/s",
    "updates/s",
    "training / bare",
    "training / paper loop",
)


def test_quick_benchmark_prints_the_table_and_writes_json(tmp_path):
    out = tmp_path / "ups.json"
    result = run_python(
        "benchmarks/updates_per_second.py",
        "--quick",
        "--config",
        str(TINY_CONFIG),
        "--json",
        str(out),
        # 196 s alone on the 2-core CI machine (issue 19); three times that, and some, so that
        # a loaded machine does not fail it
        timeout=1800,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    header = next(line for line in result.stdout.splitlines() if line.startswith("| batch"))
    for column in COLUMNS:
        assert f"| {column} |" in header, column
    assert "baseline (paper loop, 1 env, 1 update per transition)" in result.stdout
    data = json.loads(out.read_text())
    (row,) = data["rows"]
    assert row["batch"] == 4
    figures = {
        "bare": ("physics_steps_per_s", "env_steps_per_s"),
        "env": ("env_steps_per_s", "vs_bare"),
        "training": ("env_steps_per_s", "updates_per_s", "vs_bare", "vs_baseline"),
    }
    for group, keys in figures.items():
        for key in keys:
            value = row[group][key]
            assert math.isfinite(value) and value > 0, (group, key, value)
    assert row["training"]["updates_per_call"] > 0
    assert math.isfinite(data["baseline"]["env_steps_per_s"])
    assert data["header"]["device"].startswith("cpu")


def test_scripts_share_helpers_through_benchmarks_common_not_each_other():
    """A script imports another script's module only as ``benchmarks.<name>`` (the repository
    root on ``sys.path``), never by its bare name through the scripts' own folder."""
    scripts = sorted((REPO / "benchmarks").rglob("*.py"))
    names = {path.stem for path in scripts}
    bare = []
    for path in scripts:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules = [node.module or ""]
            else:
                continue
            bare += [f"{path.name}: {m}" for m in modules if m.split(".")[0] in names]
    assert bare == []
    assert {"common", "physics", "updates_per_second"} <= names


def test_git_commit_names_the_checkout():
    def git(*args):
        return subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)

    head = git("rev-parse", "--short", "HEAD")
    if head.returncode != 0:
        assert git_commit() is None  # not a git checkout
        return
    dirty = git("status", "--porcelain", "--untracked-files=no").stdout.strip()
    assert git_commit() == head.stdout.strip() + ("+dirty" if dirty else "")
