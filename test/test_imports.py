"""The package's import graph has no circle, counting imports inside functions too (a circle hidden
in a function-level import is still one: whichever side is imported first breaks when the code
moves); config classes moved out of package ``__init__`` files still import from the old path."""

from __future__ import annotations

import ast
import graphlib
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "gp3_ros"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph(root: Path = PKG) -> dict[str, set[str]]:
    """Module A -> the modules B of every ``import B`` / ``from B import x`` (x too, where x is a
    module) in A, at any depth of the file; only the project's own modules."""
    files = {module_name(f, root): f for f in root.rglob("*.py")}
    g: dict[str, set[str]] = {}
    for mod, f in files.items():
        g[mod] = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            g[mod] |= {t for t in targets if t in files and t != mod}
    return g


def circle(g: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``g`` (``[a, b, ..., a]``), or None."""
    try:
        graphlib.TopologicalSorter(g).prepare()
    except graphlib.CycleError as e:
        return e.args[1]
    return None


def test_no_import_circle_in_the_package():
    found = circle(import_graph())
    assert found is None, " -> ".join(found)


def test_the_graph_sees_a_circle_where_there_is_one(tmp_path):
    pkg = tmp_path / "gp3_ros"
    (pkg / "a").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a" / "__init__.py").write_text("from gp3_ros.a.y import Y\n")
    (pkg / "a" / "x.py").write_text("def f():\n    from gp3_ros.a import Y\n")
    (pkg / "a" / "y.py").write_text("import gp3_ros.a.x\nY = 1\n")
    g = import_graph(pkg)
    assert "gp3_ros.a.x" in g["gp3_ros.a.y"] and "gp3_ros.a" in g["gp3_ros.a.x"]
    assert set(circle(g)) == {"gp3_ros.a", "gp3_ros.a.x", "gp3_ros.a.y"}
    (pkg / "a" / "x.py").write_text("def f():\n    return 1\n")
    assert circle(import_graph(pkg)) is None


def test_predictor_config_classes_import_from_the_package_and_their_module():
    from gp3_ros.prediction import graph
    from gp3_ros.prediction.graph import config

    for name in graph.__all__:
        assert getattr(graph, name) is getattr(config, name), name
    assert graph.load_predictor_config().vehicle.model.history == 8
