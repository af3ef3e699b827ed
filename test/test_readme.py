"""The generated tables (the README's topic table, docs/parameters.md's parameter table) are the code's; this
fails when one is stale."""

import readme_tables  # tools/, on sys.path through conftest


def test_the_topic_and_parameter_tables_match_the_code():
    assert readme_tables.files() == {readme_tables.README: ("topics",), readme_tables.PARAMETERS: ("parameters",)}
    for path, names in readme_tables.files().items():
        text = path.read_text()
        assert readme_tables.render(text, names) == text, f"{path.name}: run make readme"
    assert readme_tables.main(["--check"]) == 0


def test_readme_names_exactly_the_two_setup_commands():
    text = readme_tables.README.read_text()
    block = text.split("## The two commands", 1)[1].split("```sh", 1)[1].split("```", 1)[0]
    commands = [line.split("#")[0].strip() for line in block.strip().splitlines()]
    assert commands == ["make demo", "make test"]
