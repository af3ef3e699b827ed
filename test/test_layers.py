"""The layering rule: the pure maths (model/, control/) never imports rclpy or the node layer."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parent.parent / "kiro_hydraulic"
PURE = sorted((PKG / "model").glob("*.py")) + sorted((PKG / "control").glob("*.py"))
FORBIDDEN = ("rclpy", "kiro_hydraulic.nodes", "kiro_hydraulic.cli")


def imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("path", PURE, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_pure_layers_do_not_import_ros_or_the_node_layer(path):
    bad = [n for n in imported(path) if any(n == f or n.startswith(f + ".") for f in FORBIDDEN)]
    assert not bad, f"{path.name} imports {bad}"


def test_the_pure_layers_are_not_empty():
    assert len(PURE) >= 10
