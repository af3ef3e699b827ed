"""Render the README's topic and parameter tables from the code that defines them.

    python -m kiro_hydraulic.readme_tables          # rewrite README.md in place
    python -m kiro_hydraulic.readme_tables --check  # exit 1 if README.md is stale (a test runs this)

The tables sit between ``<!-- BEGIN name -->`` / ``<!-- END name -->`` markers.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from kiro_hydraulic.config import SCHEMA, live_names, load_config
from kiro_hydraulic.topics import TOPICS

README = Path(__file__).resolve().parent.parent / "README.md"


def topic_table() -> str:
    rows = ["| topic | type | publisher | rate | QoS | content (SI units, frame base_link) |",
            "|---|---|---|---|---|---|"]
    for t in TOPICS:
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


TABLES = {"topics": topic_table, "parameters": parameter_table}


def render(text: str) -> str:
    for name, make in TABLES.items():
        pattern = re.compile(rf"(<!-- BEGIN {name} -->\n).*?(<!-- END {name} -->)", re.S)
        if not pattern.search(text):
            raise ValueError(f"README has no '{name}' table markers")
        table = make()
        text = pattern.sub(lambda m, table=table: m.group(1) + table + "\n" + m.group(2), text)
    return text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = README.read_text()
    new = render(text)
    if "--check" in argv:
        if new != text:
            print("README.md tables are stale: run `python -m kiro_hydraulic.readme_tables`", file=sys.stderr)
            return 1
        return 0
    README.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
