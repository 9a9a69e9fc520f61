"""The layers of ``docs/architecture.md`` hold: every import between mjxwalk's packages is allowed.

The doc's "Allowed imports" table names each top-level module and package of ``mjxwalk/`` and
what it may import. This test reads every file's imports with ``ast`` (module level and inside
functions alike) and fails on an import the table does not allow, and on a package the table
does not name. Imports within one package are its own business and always allowed. Nothing is
imported or run, so it takes well under a second.
"""

from __future__ import annotations

import ast
import graphlib
import re
from pathlib import Path

from .conftest import REPO

PACKAGE = REPO / "mjxwalk"
DOC = REPO / "docs" / "architecture.md"
#: The root ``__init__.py``'s name in the table.
ROOT = "__init__"


def unit_of(module: str) -> str:
    """The table's name for a dotted module of mjxwalk: its top-level module or package."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ROOT


def module_name(path: Path, package: Path = PACKAGE) -> str:
    """``mjxwalk/env/base.py`` -> ``mjxwalk.env.base``; a package's ``__init__`` is the package."""
    parts = path.relative_to(package.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """``(line, dotted name)`` of every mjxwalk module ``source`` imports, at any depth.

    ``from mjxwalk import config`` imports ``mjxwalk.config``; a name that is not a module
    (``from mjxwalk import __version__``) counts as its package's, which the caller reads as the
    package's ``__init__``. Relative imports are resolved against ``module``.
    """
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                package = module.split(".")
                package = package if is_package else package[:-1]
                package = package[: len(package) - (node.level - 1)]
                base = ".".join([*package, *([base] if base else [])])
            found += [(node.lineno, f"{base}.{alias.name}") for alias in node.names]
    return [(line, name) for line, name in found if name.split(".")[0] == "mjxwalk"]


def units_on_disk(package: Path = PACKAGE) -> set[str]:
    """The table's names for everything in ``package``: its modules, subpackages and root."""
    names = {ROOT}
    for child in package.iterdir():
        if child.suffix == ".py" and child.name != "__init__.py":
            names.add(child.stem)
        elif child.is_dir() and (child / "__init__.py").is_file():
            names.add(child.name)
    return names


def resolve_unit(name: str, units: set[str]) -> str:
    """The table name an imported ``mjxwalk.x.y`` belongs to (the root for a non-module)."""
    unit = unit_of(name)
    return unit if unit in units else ROOT


def import_edges(package: Path = PACKAGE) -> list[tuple[str, str, str, int]]:
    """``(unit, imported unit, file, line)`` for each import of one unit by another."""
    units = units_on_disk(package)
    edges = []
    for path in sorted(package.rglob("*.py")):
        module = module_name(path, package)
        mine = unit_of(module)
        source = path.read_text(encoding="utf-8")
        for line, name in imported_modules(source, module, path.name == "__init__.py"):
            theirs = resolve_unit(name, units)
            if theirs != mine:
                edges.append((mine, theirs, str(path.relative_to(package.parent)), line))
    return edges


def allowed_imports(doc: Path = DOC) -> dict[str, set[str]]:
    """The doc's table: each package's name -> the names it may import.

    Rows read ``| `name` | what it is | `a`, `b` |`` (``—`` for nothing), with ``/`` after a
    package and ``.py`` after a module, under the heading "## Allowed imports".
    """
    text = doc.read_text(encoding="utf-8")
    section = text.split("## Allowed imports", 1)[1].split("\n## ", 1)[0]
    table: dict[str, set[str]] = {}
    for row in section.splitlines():
        cells = [cell.strip() for cell in row.strip().strip("|").split("|")]
        if not row.startswith("|") or len(cells) != 3 or not cells[0].startswith("`"):
            continue
        name = _names(cells[0])
        assert len(name) == 1, f"one package a row: {row}"
        assert name[0] not in table, f"{name[0]} has two rows"
        table[name[0]] = set(_names(cells[2]))
    return table


def _names(cell: str) -> list[str]:
    return [re.sub(r"(/|\.py)$", "", n) for n in re.findall(r"`([^`]+)`", cell)]


def test_the_import_reader_sees_every_form_of_import():
    source = """
import numpy
import mjxwalk.env.base
from mjxwalk import config as config_lib, __version__
from mjxwalk.env import stepgen
from . import select
from .network import QNetwork
from .. import errors

def late():
    from mjxwalk.trainer import Trainer
"""
    found = sorted(imported_modules(source, "mjxwalk.agent.spaces", is_package=False))
    assert found == [
        (3, "mjxwalk.env.base"),
        (4, "mjxwalk.__version__"),
        (4, "mjxwalk.config"),
        (5, "mjxwalk.env.stepgen"),
        (6, "mjxwalk.agent.select"),
        (7, "mjxwalk.agent.network.QNetwork"),
        (8, "mjxwalk.errors"),
        (11, "mjxwalk.trainer.Trainer"),
    ]
    units = {ROOT, "agent", "config", "env", "errors", "trainer"}
    assert [resolve_unit(name, units) for _, name in found] == [
        "env",
        ROOT,
        "config",
        "env",
        "agent",
        "agent",
        "errors",
        "trainer",
    ]
    # in a package's __init__, "." is the package itself
    assert imported_modules("from . import plan", "mjxwalk.config", is_package=True) == [
        (1, "mjxwalk.config.plan")
    ]


def test_the_table_names_every_package_of_mjxwalk():
    table = allowed_imports()
    on_disk = units_on_disk()
    assert sorted(on_disk - set(table)) == [], "give each a row in docs/architecture.md"
    assert sorted(set(table) - on_disk) == [], "rows for packages that are not in mjxwalk/"
    named = set().union(*table.values())
    assert sorted(named - on_disk) == [], "allowed imports of packages that do not exist"


def test_the_table_is_layered():
    # a cycle in what may import what would make two packages one layer
    graphlib.TopologicalSorter(allowed_imports()).static_order()


def test_every_import_between_packages_is_one_the_table_allows():
    table = allowed_imports()
    edges = import_edges()
    # the reader finds the imports that hold the house together
    assert {("trainer", "phases"), ("env", "config"), ("phases", "env")} <= {e[:2] for e in edges}
    refused = [
        f"{where}:{line}: {mine} imports {theirs}"
        for mine, theirs, where, line in edges
        if theirs not in table.get(mine, set())
    ]
    assert refused == [], "not in docs/architecture.md's table of allowed imports"
