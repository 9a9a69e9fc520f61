"""A shipped policy: the folder ``mjxwalk.export`` writes and ``mjxwalk.evaluate`` reads.

Layout of ``policies/<name>/``::

    config.yaml       the run's resolved config (what ``mjxwalk.evaluate`` rebuilds the env from)
    checkpoints/N/    one orbax checkpoint of the policy alone (``checkpoint.save_policy``): the
                      parameters and the counters of update N, nothing a resumed run would need
    evaluation.json   the evaluation it produced (``mjxwalk.evaluate --json``)
    README.md         one line each: how it was trained, on what, for how long, at which commit

It is a run folder as far as ``mjxwalk.evaluate --run-dir`` is concerned, so the same command
evaluates, plots and renders a shipped policy and a training run. ``problems`` says what is
wrong with a folder, so that a malformed one fails its test with a reason.
"""

from __future__ import annotations

import json
from pathlib import Path

from mjxwalk import config as config_lib
from mjxwalk import rundir
from mjxwalk.errors import ConfigError, UserError

#: The most a shipped policy's checkpoint may hold, so that a clone stays small.
CHECKPOINT_LIMIT_BYTES = 5 * 1024 * 1024
EVALUATION = "evaluation.json"
README = "README.md"
#: The README's lines, in order: ``- <field>: <text>``.
README_FIELDS = ("trained", "on", "for", "commit")


def readme_text(name: str, lines: dict[str, str]) -> str:
    """The README of policy ``name``, one line per ``README_FIELDS`` entry of ``lines``."""
    body = "".join(f"- {field}: {lines[field]}\n" for field in README_FIELDS)
    return f"# {name}\n\n{body}"


def readme_lines(text: str) -> dict[str, str]:
    """The ``- field: text`` lines of a policy README, by field."""
    out = {}
    for line in text.splitlines():
        field, sep, rest = line.removeprefix("- ").partition(": ")
        if line.startswith("- ") and sep and field in README_FIELDS:
            out[field] = rest.strip()
    return out


def checkpoint_steps(folder: Path) -> list[int]:
    """The step folders under ``folder/checkpoints``, oldest first."""
    ckpts = folder / "checkpoints"
    if not ckpts.is_dir():
        return []
    return sorted(int(p.name) for p in ckpts.iterdir() if p.is_dir() and p.name.isdigit())


def folder_bytes(folder: Path) -> int:
    """The bytes of every file under ``folder``."""
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def problems(folder: str | Path) -> list[str]:
    """What keeps ``folder`` from being a shipped policy; empty when nothing does.

    Checks the layout above without loading JAX: a valid config, one checkpoint within
    ``CHECKPOINT_LIMIT_BYTES``, an evaluation JSON of that checkpoint, and a README with its
    four lines filled in. Whether the checkpoint restores is the evaluation's to say.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return [f"{folder} is not a folder"]
    found = []
    try:
        config_lib.from_dict(rundir.saved_config(folder))
    except (UserError, ConfigError) as err:
        found.append(f"config.yaml: {err}")
    steps = checkpoint_steps(folder)
    if len(steps) != 1:
        found.append(f"checkpoints/ must hold exactly one checkpoint, it holds {len(steps)}")
    else:
        size = folder_bytes(folder / "checkpoints")
        if size > CHECKPOINT_LIMIT_BYTES:
            found.append(
                f"checkpoints/ holds {size / 2**20:.1f} MB, over the"
                f" {CHECKPOINT_LIMIT_BYTES / 2**20:.0f} MB a shipped policy may hold"
                " (export it with python -m mjxwalk.export)"
            )
    found += _evaluation_problems(folder, steps)
    found += _readme_problems(folder)
    return found


def _evaluation_problems(folder: Path, steps: list[int]) -> list[str]:
    path = folder / EVALUATION
    if not path.is_file():
        return [
            f"{EVALUATION} is missing (python -m mjxwalk.evaluate --run-dir {folder}"
            f" --json {path} writes it)"
        ]
    try:
        report = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return [f"{EVALUATION} is not JSON"]
    if not isinstance(report, dict) or not {"checkpoint", "summary", "trials"} <= report.keys():
        return [f"{EVALUATION} is not an evaluation report (checkpoint, summary, trials)"]
    if len(steps) == 1 and report["checkpoint"] != steps[0]:
        return [f"{EVALUATION} evaluates checkpoint {report['checkpoint']}, not {steps[0]}"]
    return []


def _readme_problems(folder: Path) -> list[str]:
    path = folder / README
    if not path.is_file():
        return [f"{README} is missing"]
    lines = readme_lines(path.read_text(encoding="utf-8"))
    missing = [field for field in README_FIELDS if not lines.get(field)]
    if missing:
        wanted = ", ".join(f"'- {field}: ...'" for field in missing)
        return [f"{README} lacks the line{'s' * (len(missing) > 1)} {wanted}"]
    return []


def shipped(root: str | Path) -> list[Path]:
    """The policy folders under ``root`` (``policies/``), by name; none when it is missing."""
    root = Path(root)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


def load_evaluation(folder: str | Path) -> dict:
    """The policy's evaluation report (``evaluation.json``)."""
    return json.loads((Path(folder) / EVALUATION).read_text(encoding="utf-8"))
