"""Shared fixtures of the FMU suite: the built artefacts (nothing is skipped: a missing one
fails with what to run), the one full stepwise co-simulation of the session, and `report`,
which collects measured figures that the terminal summary prints (visible without -s)."""

import sys
from pathlib import Path

import pytest

# tests/ is a package (tests/__init__.py), so pytest's rootdir insertion puts the repository
# root on sys.path: `harness` imports from any working directory.
from harness import cosim


def _built(path: Path, how: str = "run ./build-fmu") -> Path:
    if not path.exists():
        pytest.fail(f"{path} is missing: {how}", pytrace=False)
    return path


_FIGURES = pytest.StashKey[list]()


@pytest.fixture
def report(request):
    """`report(title, text)`: print `text` under `title` in the terminal summary."""

    def add(title: str, text: str) -> None:
        request.config.stash.setdefault(_FIGURES, []).append((title, text))

    return add


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    figures = config.stash.get(_FIGURES, [])
    if figures:
        terminalreporter.write_sep("-", "measured figures")
        for title, text in figures:
            terminalreporter.write_line(f"{title}:")
            for line in text.splitlines():
                terminalreporter.write_line(f"    {line}")


@pytest.fixture(scope="session")
def estimator_fmu() -> Path:
    return _built(cosim.ESTIMATOR_FMU)


@pytest.fixture(scope="session")
def plant_fmu() -> Path:
    return _built(cosim.PLANT_FMU)


@pytest.fixture(scope="session")
def virtual_bench() -> Path:
    return _built(cosim.VIRTUAL_BENCH)


@pytest.fixture(scope="session")
def fmu_pack() -> Path:
    return _built(cosim.FMU_PACK)


@pytest.fixture(scope="session")
def emb_calibrate() -> Path:
    return _built(cosim.EMB_CALIBRATE, "run ./build-fmu (it builds tools/src/bin/emb-calibrate.rs)")


@pytest.fixture(scope="session")
def venv_bin() -> Path:
    """Directory of the running interpreter's scripts (fmutool lives there)."""
    return Path(sys.executable).parent


@pytest.fixture(scope="session")
def stepwise(estimator_fmu, plant_fmu, virtual_bench) -> dict:
    """The 32 s stepwise profile co-simulated through fmpy with default parameters (a few
    seconds; run once per session)."""
    return cosim.run_profile("stepwise")
