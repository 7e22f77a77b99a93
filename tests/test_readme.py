"""The documentation states what the build produces: each generated block (the variable
tables of both FMUs, the results, adaptive-mode, closed-loop (with the RMSE ratio on random and
the sensor faults on the loop closed on the estimate), sensor-fault and communication-step
figures) appears, current, in the file that holds it (`readme_tables.DOCS`; regenerate with
`python -m harness.readme_tables --write`)."""

import re
import subprocess
import sys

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


DOCS = [readme_tables.ROOT / "README.md", *sorted((readme_tables.ROOT / "docs").glob("*.md"))]


def test_readme_is_a_guide_of_at_most_200_lines():
    assert len((readme_tables.ROOT / "README.md").read_text().splitlines()) <= 200


@pytest.mark.parametrize("page", DOCS, ids=lambda p: p.name)
def test_every_relative_link_points_into_the_repository(page):
    """Markdown links and images: each relative target exists and lies inside the repository."""
    root = readme_tables.ROOT.resolve()
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        path = (page.parent / target).resolve()
        assert path.is_relative_to(root) and path.exists(), f"{page.name}: link {target}"


def test_the_quick_start_runs_and_tracks_the_force():
    """The README's fmpy example, run as a user would from the repository root."""
    code = re.search(r"```python\n(.*?)```", (readme_tables.ROOT / "README.md").read_text(), re.S).group(1)
    run = subprocess.run([sys.executable, "-c", code], cwd=readme_tables.ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    exact, estimated = map(float, re.search(r"exact (\S+) N, estimated (\S+) N", run.stdout).groups())
    # A 5 kN hold 0.9 s after the step: the estimate within 12 % (measured 4513.0 N of
    # 5018.9 N; on the default bench the hold error is of the order of the stepwise RMSE, 385 N).
    assert abs(exact - 5000) < 50 and abs(estimated - exact) < 0.12 * exact, run.stdout
