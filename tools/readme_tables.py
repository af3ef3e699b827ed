"""Render the generated tables of the docs from the code that defines them.

    make readme                                     # rewrite every file that holds a table, in place
    .venv/bin/python tools/readme_tables.py --check # exit 1 if a table is stale (test/test_readme.py)

Each table sits between ``<!-- BEGIN name -->`` / ``<!-- END name -->`` markers in the one file that
holds it (:data:`TABLES`): the topic table in README.md, the parameter table in docs/parameters.md.
A developer tool, not part of the installed package: it imports the installed kiro_hydraulic.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from kiro_hydraulic.config import SCHEMA, live_names, load_config
from kiro_hydraulic.topics import PUBLISHED

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PARAMETERS = ROOT / "docs" / "parameters.md"


def topic_table() -> str:
    rows = ["| topic | type | publisher | rate | QoS | content (SI units, frame base_link) |",
            "|---|---|---|---|---|---|"]
    for t in PUBLISHED:
        rows.append(f"| `{t.name}` | `{t.schema}` | {t.publisher} | {t.rate} | {t.qos} | {t.content} |")
    return "\n".join(rows)


def parameter_table() -> str:
    cfg = load_config("step_wall")
    rows = ["| parameter | type | allowed | default (step_wall) | description |", "|---|---|---|---|---|"]
    for p in SCHEMA:
        kind = p.kind.__name__ + (f"[{p.length}]" if p.length else "")
        value = cfg[p.name]
        shown = ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value) if p.length else (
            f"{value:g}" if isinstance(value, float) else str(value))
        if len(shown) > 60:
            shown = shown[:57] + "..."
        live = " **live** (`ros2 param set /kiro_impedance`)" if p.name in live_names("kiro_impedance") else ""
        rows.append(f"| `{p.name}` | {kind} | {p.range_text()} | {shown} | {p.description}{live} |")
    return "\n".join(rows)


TABLES = {"topics": (README, topic_table), "parameters": (PARAMETERS, parameter_table)}
"""Each generated table: the file that holds it, the function that makes it."""


def files() -> dict[Path, tuple[str, ...]]:
    """Every file that holds a generated table, with the names of its tables."""
    out: dict[Path, tuple[str, ...]] = {}
    for name, (path, _make) in TABLES.items():
        out[path] = out.get(path, ()) + (name,)
    return out


def render(text: str, names: tuple[str, ...] | None = None) -> str:
    """``text`` with the tables ``names`` (default: those :data:`TABLES` puts in README.md) made anew."""
    for name in files()[README] if names is None else names:
        make = TABLES[name][1]
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"{TABLES[name][0].name} has no '{name}' table markers")
        table = make()
        text = pattern.sub(lambda m, table=table: m.group(1) + table + "\n" + m.group(2), text)
    return text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    stale = []
    for path, names in files().items():
        text = path.read_text()
        new = render(text, names)
        if new == text:
            continue
        if "--check" in argv:
            stale.append(path.relative_to(ROOT).as_posix())
        else:
            path.write_text(new)
    if stale:
        print(f"{', '.join(stale)}: generated tables are stale: run `make readme`", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
