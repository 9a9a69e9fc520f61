"""What the bad-input tests check of a command run in this process: its one stderr line and
exit 2 (``run_cli``), and that nothing in a folder was made or changed (``file_tree``)."""

from __future__ import annotations

import importlib

import pytest

from mjxwalk.cli import run_main


def file_tree(root):
    """Every path under ``root`` with its type, size and modification time (of a link itself:
    some cases' links lead nowhere)."""
    out = {}
    for path in sorted(root.rglob("*")):
        st = path.lstat()
        out[path.relative_to(root).as_posix()] = (st.st_mode, st.st_size, st.st_mtime_ns)
    return out


def _cli(name: str):
    module = importlib.import_module(f"mjxwalk.{name}")
    return module.main, f"mjxwalk.{name}"


def run_cli(name: str, argv: list[str], capsys, caplog) -> str:
    """Runs ``mjxwalk.<name>`` on ``argv`` in-process; returns its one stderr line, having
    checked exit 2, no traceback, and no warning or error log record (pytest takes those off
    stderr, so they are checked here)."""
    main, prog = _cli(name)
    capsys.readouterr()
    caplog.clear()
    with pytest.raises(SystemExit) as caught:
        run_main(lambda: main(argv), prog)
    err = capsys.readouterr().err
    assert caught.value.code == 2, err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    noise = [(r.name, r.getMessage()[:200]) for r in caplog.records if r.levelno >= 30]
    assert not noise, noise
    assert lines[0].startswith(f"{prog}: error: "), err
    return lines[0].removeprefix(f"{prog}: error: ")
