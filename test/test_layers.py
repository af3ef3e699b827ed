"""The layering rule, checked on the source: who may import whom (docs/architecture.md, "Layers").

Lowest first; a module imports only from its own layer unit and from units listed before it.
Units that share a rank are siblings and import nothing from each other: the engine (``sim``) and the
deployment (``nodes``) are two runtimes of the same maths, and what both put on the wire lives below
them (``topics``, ``bag``). The parameter schema and the physics (``config``, ``model``) sit below every file
format: they reach neither the topic table nor bag/, also not at run time (checked in a fresh
interpreter). The pure maths (``model``, ``control``) never imports rclpy. Across units
only public names are imported (no ``_name``). The runtime package never imports tools/ (the probe,
the README table generator), which is not installed; bench/ and tools/ import anything public and reach no
private attribute (``plant._args``) of what they import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "kiro_hydraulic"

LAYERS: tuple[tuple[str, ...], ...] = (
    ("jsonsafe",),  # JSON without NaN: nothing of the project
    ("config",),  # the one parameter schema: nothing of the project either
    ("model",),  # joint names, arm, hydraulics, environment, plant: below every file format
    ("bag",),  # MCAP/CDR formats and the ROS message definitions
    ("topics",),  # the topic table: names, schemas, QoS (and what /diagnostics says on contact loss)
    ("graph",),  # the graph's nodes (with their real-time roles), executables and run parameters
    ("rt",),  # real-time process settings (a node's role from graph)
    ("control",),  # SOED, backstepping, impedance, energy tank, IK
    ("runtime",),  # the nodes' supervision around the laws, ROS-free: the engine runs it too
    ("launcher",),  # starting and watching the graph's processes (by module name: it imports no node)
    ("sim", "nodes"),  # the engine and the rclpy nodes: siblings
    ("report",),  # figures and tables from bags and sweep points
    ("cli",),  # the kiro command
)
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}

PURE = ("model", "control", "runtime")
SOURCES = sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)
OUTSIDE = sorted([*(ROOT / "test").glob("*.py"), *(ROOT / "bench").glob("*.py"), *(ROOT / "tools").glob("*.py")])
TOOLS = {p.stem for p in (ROOT / "tools").glob("*.py")}
SCRIPTS = sorted([*(ROOT / "bench").glob("*.py"), *(ROOT / "tools").glob("*.py")])


def rel(path: Path) -> str:
    return path.relative_to(PKG).as_posix()


def unit_of(module: str) -> str | None:
    """``kiro_hydraulic.sim.engine`` -> ``sim``; ``kiro_hydraulic.topics`` -> ``topics``; the bare package -> None."""
    parts = module.split(".")
    return parts[1] if parts[0] == "kiro_hydraulic" and len(parts) > 1 else None


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> list[tuple[str, list[str]]]:
    """Every import in ``path`` (in functions too), as (absolute module, [imported names])."""
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.append((base, [a.name for a in node.names]))
    return found


def _id(p: Path) -> str:
    return p.relative_to(ROOT).as_posix()


@pytest.mark.parametrize("path", SOURCES, ids=rel)
def test_modules_import_only_their_own_unit_and_the_layers_below(path):
    own = unit_of(module_name(path))
    bad = []
    for module, names in imports(path):
        targets = {unit_of(module)} if unit_of(module) else set()
        if module == "kiro_hydraulic":  # from kiro_hydraulic import topics
            targets = {n for n in names if n in RANK}
        for unit in targets:
            if own is None or unit == own:
                continue
            if RANK[unit] >= RANK[own]:
                bad.append(f"{module} ({unit}: {'a sibling' if RANK[unit] == RANK[own] else 'above'} {own})")
    assert not bad, f"{rel(path)} imports upwards or sideways: {bad}"


@pytest.mark.parametrize("path", SOURCES + OUTSIDE, ids=_id)
def test_only_public_names_are_imported_from_another_unit(path):
    own = unit_of(module_name(path)) if path.is_relative_to(PKG) else "outside"
    bad = []
    for module, names in imports(path):
        unit = unit_of(module)
        if unit is None or unit == own:
            continue
        private = [n for n in names if n.startswith("_")]
        private += [m for m in module.split(".") if m.startswith("_") and m != "__init__"]
        bad += [f"{module}.{n}" for n in private]
    assert not bad, f"{_id(path)} imports private names of another unit: {bad}"


def private_attributes(path: Path) -> list[str]:
    """``obj._name`` in ``path`` on anything but ``self`` / ``cls`` (dunders apart), with its line."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.endswith("__"):
            if not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                found.append(f"{ast.unparse(node)} (line {node.lineno})")
    return found


@pytest.mark.parametrize("path", SCRIPTS, ids=_id)
def test_bench_and_tools_reach_no_private_attribute(path):
    bad = private_attributes(path)
    assert not bad, f"{_id(path)} uses private attributes: {bad}"


@pytest.mark.parametrize("path", [p for p in SOURCES if p.relative_to(PKG).parts[0] in PURE], ids=rel)
def test_pure_layers_do_not_import_ros(path):
    bad = [m for m, _ in imports(path) if m == "rclpy" or m.startswith("rclpy.")]
    assert not bad, f"{rel(path)} imports {bad}"


@pytest.mark.parametrize("path", SOURCES, ids=rel)
def test_the_runtime_package_does_not_import_tools(path):
    bad = [m for m, _ in imports(path) if m.split(".")[0] in TOOLS]
    assert not bad, f"{rel(path)} imports {bad} from tools/ (not installed)"


def test_every_unit_of_the_package_has_a_layer():
    units = {unit_of(module_name(p)) for p in SOURCES} - {None}
    assert units == set(RANK), (units, set(RANK))
    assert len([p for p in SOURCES if unit_of(module_name(p)) in PURE]) >= 10


def test_the_checker_sees_an_upward_import_a_sibling_and_a_private_name(tmp_path, monkeypatch):
    """The rule can fail: a control module importing sim, a sim module importing nodes, the model importing the
    topic table, the schema importing bag/, a private name, a benchmark reaching a private attribute."""
    pkg = tmp_path / "kiro_hydraulic"
    (pkg / "control").mkdir(parents=True)
    (pkg / "sim").mkdir()
    (pkg / "model").mkdir()
    (pkg / "control" / "x.py").write_text("from kiro_hydraulic.sim.engine import Engine\n")
    (pkg / "model" / "w.py").write_text("from kiro_hydraulic.topics import JOINT_NAMES\n")
    (pkg / "config.py").write_text("def f():\n    from kiro_hydraulic.bag import cdr\n")
    (pkg / "sim" / "y.py").write_text("def f():\n    from kiro_hydraulic.nodes import waitloop\n")
    (pkg / "sim" / "z.py").write_text("from ..model.plant import _kernel\n")
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    monkeypatch.setitem(globals(), "PKG", pkg)
    for path in (pkg / "control" / "x.py", pkg / "sim" / "y.py", pkg / "model" / "w.py", pkg / "config.py"):
        with pytest.raises(AssertionError, match="upwards or sideways"):
            test_modules_import_only_their_own_unit_and_the_layers_below(path)
    with pytest.raises(AssertionError, match="private"):
        test_only_public_names_are_imported_from_another_unit(pkg / "sim" / "z.py")
    (tmp_path / "bench").mkdir()
    (tmp_path / "bench" / "b.py").write_text("def f(plant, e):\n    return plant._args, e.__doc__\n")
    with pytest.raises(AssertionError, match=r"plant\._args \(line 2\)"):
        test_bench_and_tools_reach_no_private_attribute(tmp_path / "bench" / "b.py")


def test_the_model_and_the_schema_reach_no_file_format():
    """Importing the plant and the schema in a fresh interpreter loads neither the topic table nor bag/, and
    validating a configuration (which parses ``graph.inject`` and ``graph.trusted_writers``) neither."""
    import subprocess
    import sys

    code = ("import sys; import kiro_hydraulic.model.plant, kiro_hydraulic.config as c; c.load_config('step_wall'); "
            "bad = [m for m in ('kiro_hydraulic.topics', 'kiro_hydraulic.bag') if m in sys.modules]; "
            "assert not bad, bad")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_the_schema_spells_the_topic_lists_of_the_topic_table():
    """config.py names the topics ``graph.inject`` and ``graph.trusted_writers`` may name, as it may not import
    the table (above): they are the table's."""
    from kiro_hydraulic import config as C
    from kiro_hydraulic import topics as T

    assert C.FAULT_TOPICS == tuple(t.name for t in T.TOPICS if t.name not in (T.CLOCK, T.DIAGNOSTICS,
                                                                               T.PARAMETER_EVENTS))
    assert C.INPUT_TOPICS == tuple(t.name for t in T.TOPICS if t.readers and t.publisher.startswith("kiro_"))
    assert set(C.OFFSET_TOPICS) <= set(C.FAULT_TOPICS)
