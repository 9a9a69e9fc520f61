"""The config reference, generated from ``schema.py``: every key, its default and what it does.

``markdown()`` reads the sections' dataclasses for the keys and defaults, and ``schema.py``'s
own source for the comments beside and above each field, so ``docs/config.md`` cannot drift
from the code: ``python -m mjxwalk.config --table > docs/config.md`` rewrites it, and a test
checks that the committed file is what this prints.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect

from mjxwalk.atlas import CONTACT_SETS
from mjxwalk.config import schema

#: Keys whose value is one of a fixed set, and the set (as ``validate`` checks it).
CHOICES = {
    ("", "phase"): schema.PHASES,
    ("sim", "contacts"): tuple(CONTACT_SETS),
    ("env", "command_base"): schema.COMMAND_BASES,
    ("env", "keep_target"): schema.KEEP_TARGETS,
    ("env", "on_goal"): schema.ON_GOAL,
    ("env", "observation_frame"): schema.OBSERVATION_FRAMES,
    ("agent", "activation"): schema.ACTIVATIONS,
    ("agent", "optimizer"): schema.OPTIMIZERS,
    ("agent", "value"): schema.VALUE_KINDS,
    ("train", "mode"): schema.UPDATE_MODES,
    ("steps", "explorer"): schema.EXPLORERS,
    ("shaping", "per"): schema.SHAPING_PER,
}

HEADER = """\
# Config keys

Every key a config file (`configs/*.yaml`) or `--set section.key=value` may set, with its
default. A file need only give the keys it changes. Generated from `mjxwalk/config/schema.py`
by `python -m mjxwalk.config --table > docs/config.md`; do not edit by hand.
"""


def field_comments(cls: type) -> dict[str, str]:
    """The comments of each field of dataclass ``cls`` in its source: the block of comment lines
    right above the field, then the one after it on its line."""
    lines, first = inspect.getsourcelines(cls)
    tree = ast.parse(inspect.getsource(cls))
    out = {}
    for node in tree.body[0].body:
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        index = node.lineno - 1
        above = []
        for line in reversed(lines[:index]):
            stripped = line.strip()
            if not stripped.startswith("#"):
                break
            above.insert(0, stripped.lstrip("#").strip())
        code = lines[node.end_lineno - 1]
        inline = code.split("  # ", 1)[1].strip() if "  # " in code else ""
        out[node.target.id] = " ".join(part for part in (*above, inline) if part)
    return out


def format_default(value) -> str:
    """A default as a YAML file would write it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple | list):
        return "[" + ", ".join(format_default(v) for v in value) + "]"
    if isinstance(value, str):
        return f"'{value}'" if value == "" else value
    return repr(value)


def sentence(comment: str) -> str:
    """A source comment as a table cell: ending in a full stop, with reST's double backquotes
    as Markdown's single ones."""
    text = comment.replace("``", "`").strip()
    return text if not text or text.endswith(".") else text + "."


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def section_table(section: str, cls: type, fields: list[dataclasses.Field]) -> str:
    comments = field_comments(cls)
    rows = ["| key | default | what it does |", "| --- | --- | --- |"]
    for field in fields:
        default = field.default
        if default is dataclasses.MISSING:
            default = field.default_factory()
        description = sentence(comments.get(field.name, ""))
        choices = CHOICES.get((section, field.name))
        if choices:
            options = ", ".join(f"`{c}`" for c in choices)
            description = f"{description} One of {options}.".strip()
        name = f"{section}.{field.name}" if section else field.name
        rows.append(f"| `{name}` | `{format_default(default)}` | {_cell(description)} |")
    return "\n".join(rows) + "\n"


def markdown() -> str:
    """``docs/config.md``: one table per section of ``schema.Config``, in its order."""
    top = [f for f in dataclasses.fields(schema.Config) if not _is_section(f)]
    parts = [HEADER, "\n## Top level\n\n", section_table("", schema.Config, top)]
    for field in dataclasses.fields(schema.Config):
        if not _is_section(field):
            continue
        cls = type(field.default_factory())
        doc = inspect.cleandoc(cls.__doc__ or "").split("\n\n")[0].replace("\n", " ")
        parts += [f"\n## `{field.name}`\n\n{doc}\n\n"]
        parts.append(section_table(field.name, cls, list(dataclasses.fields(cls))))
    return "".join(parts)


def _is_section(field: dataclasses.Field) -> bool:
    return field.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(
        field.default_factory
    )
