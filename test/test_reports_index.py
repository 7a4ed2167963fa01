"""reports/ holds only what a document cites, each with the command that regenerates it:
every file there is listed in reports/README.md, and every report the index lists exists."""

from __future__ import annotations

import fnmatch
import re
from pathlib import Path

REPORTS = Path(__file__).resolve().parents[1] / "reports"


def _index_rows() -> list[tuple[list[str], str]]:
    """(the row's report patterns, its command cell) for each table row of reports/README.md."""
    rows = []
    for line in (REPORTS / "README.md").read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`"):
            continue
        names = re.findall(r"`([^`]+)`", cells[0])
        rows.append(([n.replace("<run>", "*").replace("<name>", "*") for n in names], cells[2]))
    return rows


def test_every_report_in_the_tree_is_indexed_with_a_command():
    rows = _index_rows()
    assert rows, "reports/README.md has no table of reports"
    for _, command in rows:
        assert "gp3 " in command or "python -m " in command, f"a row without a command: {command}"
    files = [p.relative_to(REPORTS).as_posix() for p in REPORTS.rglob("*")
             if p.is_file() and p.name != "README.md"]
    unlisted = [f for f in files if not any(fnmatch.fnmatch(f, pat) for pats, _ in rows
                                            for pat in pats)]
    assert not unlisted, f"reports not in reports/README.md (cite them in a doc and index them, " \
                         f"or remove them): {unlisted}"


def test_every_indexed_report_exists():
    files = [p.relative_to(REPORTS).as_posix() for p in REPORTS.rglob("*") if p.is_file()]
    missing = [pat for pats, _ in _index_rows() for pat in pats
               if not any(fnmatch.fnmatch(f, pat) for f in files)]
    assert not missing, f"reports/README.md lists reports that are not in the tree: {missing}"
