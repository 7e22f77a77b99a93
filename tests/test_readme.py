"""The README states what the FMUs are: its variable tables equal the packaged
modelDescription.xml (regenerate them with `python -m harness.readme_tables`)."""

import pytest

from harness import cosim, readme_tables

README = (cosim.ROOT / "README.md").read_text()


@pytest.mark.parametrize("name", sorted(readme_tables.FMUS))
def test_readme_variable_table_equals_the_model_description(name):
    assert readme_tables.marked(name) in README, f"README's {name} table is stale: python -m harness.readme_tables"
