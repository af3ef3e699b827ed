"""The README's tables are generated from the code; this fails when they are stale."""

import readme_tables  # tools/, on sys.path through conftest


def test_readme_topic_and_parameter_tables_match_the_code():
    text = readme_tables.README.read_text()
    assert readme_tables.render(text) == text, "run: make readme"


def test_readme_names_exactly_the_two_setup_commands():
    text = readme_tables.README.read_text()
    block = text.split("## The two commands", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    commands = [line.split("#")[0].strip() for line in block.strip().splitlines()]
    assert commands == ["make demo", "make test"]
