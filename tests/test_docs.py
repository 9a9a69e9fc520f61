"""The docs cannot rot: every command line they show is checked against the code.

For every ``python -m mjxwalk.*`` command in README.md, ``docs/*.md`` and ``benchmarks/**/*.md``
(in code blocks, in inline code, and in the README's table of flags): the module exists and has
a ``build_parser()``; every ``--flag`` is one its parser accepts; every ``--set KEY=VALUE`` is a
config key that takes that value (on the command's ``--config``, or the defaults); every config
named (``--config``, or a bare name looked up in ``configs/``) and every repository path an
input names (``configs/``, ``policies/``, ``tests/``, ``benchmarks/``, ...) exists. Outputs
(``--out``, ``--json``, ``--video``, ``--plots``) and placeholders in capitals (``DIR``,
``RUN``, ``N``) are not looked up. ``python benchmarks/...`` and ``bash benchmarks/...`` name
scripts that exist, and every relative Markdown link leads to a file. ``docs/config.md`` is
what ``python -m mjxwalk.config --table`` prints.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import shlex
from pathlib import Path

import pytest

from mjxwalk import config as config_lib
from mjxwalk.config import table
from mjxwalk.errors import ConfigError

from .conftest import REPO

DOCS = sorted(
    {
        REPO / "README.md",
        *(REPO / "docs").glob("*.md"),
        *(REPO / "benchmarks").rglob("*.md"),
    }
)
COMMAND = re.compile(r"python -m (mjxwalk(?:\.\w+)*)")
SCRIPT = re.compile(r"(?:python|bash) (benchmarks/[\w/.-]+\.(?:py|sh))")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
#: Flags whose value is written, not read: never looked up.
OUTPUT_FLAGS = {"--out", "--json", "--video", "--plots"}
#: Repository folders a command's input may name.
REPO_PREFIXES = ("configs/", "policies/", "tests/", "benchmarks/", "docs/", "assets/")
PLACEHOLDER = re.compile(r"\b[A-Z][A-Z_]*\b|\.\.\.|<[^>]*>")


def blocks(text: str) -> list[tuple[int, list[str], bool]]:
    """The text's blocks (runs of lines between blank lines) as (first line number, lines,
    whether it is code: fenced, or every line indented by four spaces)."""
    out, current, start, fenced = [], [], 0, False
    for number, line in enumerate(text.splitlines(), start=1):
        if line.strip().startswith("```"):
            if current:
                out.append((start, current, fenced))
            current, start, fenced = [], number + 1, not fenced
            continue
        if not line.strip() and not fenced:
            if current:
                out.append((start, current, False))
            current = []
            continue
        if not current:
            start = number
        current.append(line)
    if current:
        out.append((start, current, fenced))
    return [
        (start, lines, code or all(line.startswith("    ") for line in lines))
        for start, lines, code in out
    ]


def joined(lines: list[str]) -> list[tuple[int, str]]:
    """Code lines with their ``\\`` continuations joined, each with the offset of its first."""
    out: list[tuple[int, str]] = []
    pending, first = "", 0
    for offset, line in enumerate(lines):
        if not pending:
            first = offset
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        out.append((first, pending + line))
        pending = ""
    if pending:
        out.append((first, pending))
    return out


def shell_words(text: str) -> list[str]:
    """The words of one command, up to a shell comment, operator or redirection."""
    text = re.split(r"\s(?:#|&&|\|\||\||;|>|2>)", " " + text, maxsplit=1)[0]
    try:
        return shlex.split(text)
    except ValueError:  # an unbalanced quote: a prose fragment, split on spaces
        return text.split()


def commands(path: Path) -> list[tuple[int, str, list[str]]]:
    """Every ``python -m mjxwalk.*`` command of a doc: (line, module, its words)."""
    found = []
    for start, lines, code in blocks(path.read_text(encoding="utf-8")):
        if code:
            for offset, line in joined(lines):
                for match in COMMAND.finditer(line):
                    found.append((start + offset, match[1], shell_words(line[match.end() :])))
            continue
        table = all(line.lstrip().startswith("|") for line in lines)
        # a table's rows stand alone; prose is joined, so inline code may wrap
        units = lines if table else [" ".join(line.strip() for line in lines)]
        for offset, text in enumerate(units):
            for match in COMMAND.finditer(text):
                before = text[: match.start()]
                if before.count("`") % 2 == 0:
                    continue  # prose, not a command
                span = text[match.end() :].split("`", 1)[0]
                if table and before.strip() == "| `" and not span.strip():
                    # a row that names a command: its other cells hold the command's flags
                    span = " ".join(re.findall(r"`(--[a-z-]+)[^`]*`", text[match.end() :]))
                found.append((start + offset * table, match[1], shell_words(span)))
    return found


def parser_of(module: str):
    spec = importlib.util.find_spec(module)
    if spec is None:
        raise LookupError(f"no module {module}")
    if spec.submodule_search_locations is not None:  # a package: python -m runs its __main__
        module += ".__main__"
    build = getattr(importlib.import_module(module), "build_parser", None)
    if build is None:
        raise LookupError(f"{module} has no build_parser()")
    return build()


def config_file(name: str) -> Path | None:
    """A ``--config`` value as ``mjxwalk.train`` resolves it, or None when there is none."""
    for candidate in (REPO / name, REPO / "configs" / name, REPO / "configs" / f"{name}.yaml"):
        if candidate.is_file():
            return candidate
    return None


def command_problems(module: str, words: list[str]) -> list[str]:
    """What is wrong with one command line; empty when nothing is."""
    try:
        parser = parser_of(module)
    except (LookupError, ImportError) as err:
        return [str(err)]
    flags = set(parser._option_string_actions)
    words = [w.strip("[]") for w in words]
    words = [w for w in words if w and w not in ("...", "|")]
    problems, overrides, config, consumed = [], [], None, set()
    for index, word in enumerate(words):
        if index in consumed:
            continue
        if not word.startswith("--"):
            named = word.startswith(REPO_PREFIXES) and not PLACEHOLDER.search(word)
            if named and not (REPO / word).exists():
                problems.append(f"{word}: no such path")
            continue
        flag, equals, value = word.partition("=")
        if flag not in flags:
            problems.append(f"{module} has no flag {flag}")
        if not equals and index + 1 < len(words) and not words[index + 1].startswith("--"):
            value = words[index + 1]
            consumed.add(index + 1)
        if not value or PLACEHOLDER.search(value) or flag in OUTPUT_FLAGS:
            continue
        if flag == "--config":
            config = config_file(value)
            if config is None:
                problems.append(f"--config {value}: no such file, nor in configs/")
        elif flag == "--set":
            overrides.append(value)
        elif value.startswith(REPO_PREFIXES) and not (REPO / value).exists():
            problems.append(f"{flag} {value}: no such path")
    if overrides:
        try:
            if config is not None:
                config_lib.load(config, overrides)
            else:
                config_lib.from_dict({}, overrides)
        except ConfigError as err:
            problems.append(f"--set {' '.join(overrides)}: {err}")
    return problems


def doc_problems(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    name = path.relative_to(REPO)
    problems = []
    for line, module, words in commands(path):
        problems += [f"{name}:{line}: {p}" for p in command_problems(module, words)]
    for script in SCRIPT.findall(text):
        if not (REPO / script).is_file():
            problems.append(f"{name}: no script {script}")
    for target in LINK.findall(text):
        if "://" in target or target.startswith("mailto:"):
            continue
        if not (path.parent / target).exists():
            problems.append(f"{name}: the link {target} leads nowhere")
    return problems


@pytest.mark.parametrize("path", DOCS, ids=[str(p.relative_to(REPO)) for p in DOCS])
def test_every_command_flag_config_and_path_of_a_doc_is_real(path):
    problems = doc_problems(path)
    assert not problems, "\n".join(problems)


def test_the_docs_hold_commands_to_check():
    # the extraction finds what the README shows: a quick start without commands would pass
    found = {(module, tuple(words)) for _, module, words in commands(REPO / "README.md")}
    assert ("mjxwalk.train", ("--config", "configs/low_level.yaml")) in found
    assert any(module == "mjxwalk.evaluate" and "--video" in words for module, words in found)
    assert sum(len(commands(path)) for path in DOCS) > 40


def test_a_wrong_flag_config_key_or_path_is_caught():
    assert command_problems("mjxwalk.train", ["--config", "low_level.yaml", "--steps", "4"]) == [
        "mjxwalk.train has no flag --steps"
    ]
    assert command_problems("mjxwalk.evaluate", ["--run-dir", "policies/none", "--json", "x"]) == [
        "--run-dir policies/none: no such path"
    ]
    assert command_problems("mjxwalk.train", ["--config", "nope.yaml"]) == [
        "--config nope.yaml: no such file, nor in configs/"
    ]
    (problem,) = command_problems(
        "mjxwalk.train", ["--config", "low_level.yaml", "--set", "env.num_env=4"]
    )
    assert problem.startswith("--set env.num_env=4: ")
    assert command_problems("mjxwalk.nope", []) == ["no module mjxwalk.nope"]
    # placeholders and outputs are not looked up
    assert command_problems("mjxwalk.evaluate", ["--run-dir", "DIR", "--video", "a/b.mp4"]) == []


def test_code_and_inline_commands_are_extracted_whole(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(
        "Run `python -m mjxwalk.train --config\nlow_level.yaml --set seed=1` first.\n\n"
        "    python -m mjxwalk.evaluate --run-dir runs/a \\\n"
        "        --episodes 4   # a comment --nope\n\n"
        "| `python -m mjxwalk.export` | `--run-dir RUN`; `--out DIR` |\n"
    )
    assert commands(doc) == [
        (1, "mjxwalk.train", ["--config", "low_level.yaml", "--set", "seed=1"]),
        (4, "mjxwalk.evaluate", ["--run-dir", "runs/a", "--episodes", "4"]),
        (7, "mjxwalk.export", ["--run-dir", "--out"]),
    ]


def test_the_config_reference_is_generated_from_the_schema():
    committed = (REPO / "docs" / "config.md").read_text(encoding="utf-8")
    assert committed == table.markdown(), "run: python -m mjxwalk.config --table > docs/config.md"


def test_the_config_reference_has_every_key_with_its_default():
    text = table.markdown()
    defaults = config_lib.to_dict(config_lib.Config())
    for section, keys in defaults.items():
        if not isinstance(keys, dict):
            assert f"| `{section}` |" in text
            continue
        for key in keys:
            assert f"| `{section}.{key}` |" in text, f"{section}.{key}"
    assert "| `agent.gamma` | `0.5` |" in text
    assert "| `agent.hidden` | `[256, 256]` |" in text
    assert "| `train.total_updates` | `200000` |" in text
    assert "| `env.num_envs` | `auto` |" in text
    assert "One of `replay`, `paper`." in text
