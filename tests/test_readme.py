"""The documentation states what the build produces: each generated block (the variable
tables of both FMUs, the results table) appears, current, in the file that holds it
(`readme_tables.DOCS`; regenerate with `python -m harness.readme_tables --write`)."""

import pytest

from harness import readme_tables


@pytest.mark.parametrize("name", sorted(readme_tables.DOCS))
def test_generated_block_is_current(name):
    path = readme_tables.DOCS[name]
    assert path.exists(), f"{path} is missing"
    assert readme_tables.marked(name) in path.read_text(), (
        f"{path.name}'s {name} block is stale or unmarked: python -m harness.readme_tables --write"
    )


def test_every_fmu_has_its_variable_table():
    assert set(readme_tables.FMUS) <= set(readme_tables.DOCS)
