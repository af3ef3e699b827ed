"""The project's docs stand alone and match the code: no reference outside the repository, every cited
section of docs/equations.md exists and every equation the code cites is in it, docs/architecture.md's
QoS table is the profiles of nodes/qos.py, the README topic table lists every published topic, the README's
docs index lists every document and every docs/ path a document names exists."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.nodes import qos as node_qos
from kiro_hydraulic.nodes.adapter import NodeAdapter

ROOT = Path(__file__).resolve().parents[1]
TREES = ("kiro_hydraulic", "config", "docs", "test", "bench", "launch")
OUTSIDE = ("EQUATIONS" + ".md", "DESIGN" + ".md", "../" + "shared", "/work/" + "shared")  # split: not a hit here


def _texts():
    files = [ROOT / "README.md"] + [p for t in TREES for p in (ROOT / t).rglob("*")
                                    if p.is_file() and p.suffix in (".py", ".md", ".yaml", ".txt", "") and
                                    "__pycache__" not in p.parts]
    return {p: p.read_text(errors="replace") for p in files}


def test_no_reference_points_outside_the_repository():
    hits = [f"{p.relative_to(ROOT)}: {word}" for p, text in _texts().items() for word in OUTSIDE if word in text]
    assert not hits, hits


def test_every_cited_section_of_the_equations_exists():
    headings = set(re.findall(r"^## (§\d+)", (ROOT / "docs/equations.md").read_text(), re.M))
    cited = {(p.relative_to(ROOT), s) for p, text in _texts().items()
             for s in re.findall(r"docs/equations\.md (§\d+)", text)}
    assert cited, "nothing cites docs/equations.md"
    assert not [c for c in cited if c[1] not in headings], headings


def _numbers(text: str) -> set[int]:
    out = set()
    for a, b in re.findall(r"eq\. ?\(?(\d+)\)?(?:\s*[–-]\s*\(?(\d+)\)?)?", text):
        out |= set(range(int(a), int(b or a) + 1))
    return out


def test_every_equation_the_code_cites_is_in_equations_md():
    doc = (ROOT / "docs/equations.md").read_text()
    covered = set()
    for heading in re.findall(r"^## §\d+ .*$", doc, re.M):
        covered |= _numbers(heading)
    code = set()
    for p in (ROOT / "kiro_hydraulic").rglob("*.py"):
        code |= _numbers(p.read_text())
    assert code and code <= covered, sorted(code - covered)
    assert covered >= set(range(1, 53))  # the paper's equations 1-52, each under a section


def _qos_text(profile) -> str:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

    rel = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best_effort"}[profile.reliability]
    dur = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient_local"}[
        profile.durability]
    hist = {HistoryPolicy.KEEP_LAST: f"keep_last {profile.depth}", HistoryPolicy.KEEP_ALL: "keep_all"}[profile.history]
    return f"{rel}, {dur}, {hist}"


def test_architecture_qos_table_is_the_code():
    text = (ROOT / "docs/architecture.md").read_text()
    table = text[text.index("## QoS per topic"):].split("\n## ")[0]
    rows = [r.split("|")[1:-1] for r in table.splitlines() if r.startswith("| ") and "`" in r]
    named = [(c.strip().strip("`"), q.strip()) for _t, c, q, _w in rows if re.fullmatch(r"`\w+`", c.strip())]
    assert len(named) >= 5
    for name, qos in named:
        assert _qos_text(getattr(node_qos, name)) == qos, name
    realtime = [r for r in rows if "realtime" in r[0]]
    assert realtime and all(r[1].strip() in ("`NEWEST`", "`ENCODER_CHAIN`") for r in realtime)
    encoders = [r for r in realtime if "joint_states" in r[0] and "chamber_pressures" not in r[0]]
    assert [r[1].strip() for r in encoders] == ["`ENCODER_CHAIN`"], "the controller's joint_states row"


@pytest.mark.parametrize("module", ["plant_node", "estimator_node", "controller_node", "impedance_node"])
def test_readme_topic_table_lists_every_published_topic(module):
    import importlib

    mod = importlib.import_module(f"kiro_hydraulic.nodes.{module}")
    node_classes = [c for c in vars(mod).values() if isinstance(c, type) and issubclass(c, NodeAdapter)
                    and c is not NodeAdapter]
    published = {t.name for t in T.PUBLISHED}
    readme = (ROOT / "README.md").read_text()
    for cls in node_classes:
        for topic in (*cls.publishes, T.DIAGNOSTICS):
            assert topic in published and f"| `{topic}` |" in readme, (cls.name, topic)


@pytest.mark.parametrize("module", ["plant_node", "estimator_node", "controller_node", "impedance_node"])
def test_the_topics_a_node_reads_are_those_the_topic_table_lists_it_for(module):
    """Each ``self.listen(T.X, ...)`` of a node's source against the ``readers`` of the topic table, both ways:
    the join handshake waits for exactly the readers the table names."""
    import ast
    import importlib

    mod = importlib.import_module(f"kiro_hydraulic.nodes.{module}")
    (cls,) = [c for c in vars(mod).values()
              if isinstance(c, type) and issubclass(c, NodeAdapter) and c is not NodeAdapter]
    listened = {getattr(T, call.args[0].attr) for call in ast.walk(ast.parse(Path(mod.__file__).read_text()))
                if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) and call.func.attr == "listen"}
    assert listened == {t.name for t in T.PUBLISHED if cls.name in t.readers} - {T.DIAGNOSTICS}, cls.name


def test_the_readme_is_a_door_with_the_whole_docs_index():
    """At most 250 lines, and its docs index names every file of docs/ and docs/decisions/, one line each."""
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    index = readme.split("\n## Docs\n", 1)[1]
    listed = re.findall(r"^- (docs/\S+\.md): \S", index, re.M)
    present = sorted(p.relative_to(ROOT).as_posix() for d in ("docs", "docs/decisions")
                     for p in (ROOT / d).glob("*.md"))
    assert sorted(listed) == present


def test_every_docs_path_a_document_names_exists():
    """``docs/x.md`` and ``docs/decisions/NNNN`` as written in the README, the docs and the sources: the file is there
    (a moved section leaves no dangling pointer)."""
    missing = []
    for p, text in _texts().items():
        if p == Path(__file__).resolve():
            continue  # its own patterns
        for ref in set(re.findall(r"docs/[\w/.-]*\w", text)):
            number = re.fullmatch(r"docs/decisions/(\d{4})\b.*", ref)
            ok = (any((ROOT / "docs/decisions").glob(f"{number.group(1)}-*.md")) if number and
                  not (ROOT / ref).exists() else (ROOT / ref).exists())
            if not ok:
                missing.append(f"{p.relative_to(ROOT)}: {ref}")
    assert not missing, missing
