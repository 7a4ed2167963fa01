"""The architecture's two lines: rclpy only under gp3_ros/nodes/, and the core never importing
the command line (the CLI and the benchmarks are adapters over the core, not the other way)."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "gp3_ros"
ADAPTERS = ("cli", "benchmarks", "nodes")


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_rclpy_only_in_nodes_and_core_never_imports_the_cli():
    rclpy_outside, core_to_cli = [], []
    for f in PKG.rglob("*.py"):
        part = f.relative_to(PKG).parts[0]
        mods = _imports(f)
        if part != "nodes" and any(m == "rclpy" or m.startswith("rclpy.") for m in mods):
            rclpy_outside.append(str(f))
        if part not in ADAPTERS and any(m.startswith("gp3_ros.cli") for m in mods):
            core_to_cli.append(str(f))
    assert not rclpy_outside and not core_to_cli, (rclpy_outside, core_to_cli)
