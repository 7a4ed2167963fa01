"""Package ``__init__`` files define no classes: a config class lives in a module of its own
(``rules/config.py``, ``prediction/graph/config.py``), so importing a package for its config never
drags in (or circles back through) the package's code."""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "gp3_ros"


def classes_in_init_files(root: Path = PKG) -> list[str]:
    """``path:line ClassName`` of every class defined at the top of a package ``__init__.py``."""
    out = []
    for f in sorted(root.rglob("__init__.py")):
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, ast.ClassDef):
                out.append(f"{f.relative_to(root.parent)}:{node.lineno} {node.name}")
    return out


def test_no_package_init_file_defines_a_class():
    assert classes_in_init_files() == []


def test_a_class_in_an_init_file_is_found(tmp_path):
    pkg = tmp_path / "gp3_ros" / "a"
    pkg.mkdir(parents=True)
    (pkg.parent / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from dataclasses import dataclass\n\n\n@dataclass\n"
                                     "class AConfig:\n    x: int = 1\n")
    assert classes_in_init_files(pkg.parent) == ["gp3_ros/a/__init__.py:5 AConfig"]

