"""Portability of the packaged FMUs: the linux64 libraries need no glibc newer than 2.17, the
win64 DLLs import system DLLs only, and a small C master (tests/portability/fmi_master.c)
co-simulates the stepwise profile natively, under wine with the win64 DLLs, and in a Debian
bullseye root (glibc 2.31) made with debootstrap, against the run through fmpy.

The wine prefix and the bullseye root are cached under target/portability/ (delete them to
start cold); tests/run installs wine, mingw-w64 and debootstrap.

Under wine the closed loop is byte-identical to linux64: the plant takes its transcendental
functions (exp, expm1, sin, cos, tan, atan) from the `libm` crate, the same code on every
platform. (With the platform's own, mingw-w64's expm1 and msvcrt's exp and sin differed from
glibc's in the last bit for some arguments, and the plant's ADC and encoder quantisation turned
that into whole counts from row 2,502 of the stepwise run.) The estimator alone is
bit-identical too: replayed on the linux64 run's plant outputs, it writes that run's CSV again
byte for byte.
"""

import filecmp
import os
import re
import shutil
import subprocess
import time
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description

from harness import cosim

ROOT = cosim.ROOT
SOURCES = ROOT / "tests" / "portability"
CACHE = ROOT / "target" / "portability"
HEADERS = Path(fmpy.__file__).parent / "c-code"
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"]
MINGW_GCC = "x86_64-w64-mingw32-gcc"
MAX_GLIBC = (2, 17)
OLD_RELEASE = "bullseye"
"""Debian 11, glibc 2.31; buster (2.28) is gone from the machine's mirror (only the archive
host, unreachable here, has it)."""

SYSTEM_DLLS = re.compile(
    r"(kernel32|kernelbase|ntdll|msvcrt|ucrtbase|advapi32|bcrypt|bcryptprimitives|userenv|ws2_32|"
    r"user32|gdi32|shell32|ole32|oleaut32|secur32|crypt32|ncrypt|dbghelp|psapi|synchronization|"
    r"api-ms-win-[a-z0-9-]+)\.dll",
    re.IGNORECASE,
)
"""Windows' own DLLs; no mingw runtime (libgcc_s_seh-1, libwinpthread-1, libstdc++-6)."""


def _tool(name: str, package: str) -> str:
    path = shutil.which(name)
    if not path:
        pytest.fail(f"{name} is missing: run tests/run (it installs {package})", pytrace=False)
    return path


def _run(args, **kwargs) -> subprocess.CompletedProcess:
    """Runs `args`, failing the test with its output unless it exits 0."""
    run = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kwargs)
    if run.returncode != 0:
        pytest.fail(f"{' '.join(map(str, args))} exited {run.returncode}:\n{run.stdout}\n{run.stderr}", pytrace=False)
    return run


def _identifier(fmu: Path) -> str:
    return read_model_description(str(fmu)).coSimulation.modelIdentifier


# ---- the built archives -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def work(tmp_path_factory, estimator_fmu, plant_fmu, virtual_bench) -> Path:
    """A folder with both FMUs extracted (plant/, estimator/) and the stepwise profile."""
    work = tmp_path_factory.mktemp("portability")
    for name, fmu in (("plant", plant_fmu), ("estimator", estimator_fmu)):
        with zipfile.ZipFile(fmu) as z:
            z.extractall(work / name)
    (work / "stepwise.csv").write_text(_run([virtual_bench, "profile", "stepwise"]).stdout)
    return work


def _libraries(work: Path, platform: str, suffix: str) -> dict:
    found = {}
    for name in ("plant", "estimator"):
        identifier = _identifier_in(work / name)
        path = work / name / "binaries" / platform / f"{identifier}{suffix}"
        assert path.is_file(), f"{path.relative_to(work)} is not in the .fmu: run ./build-fmu"
        found[identifier] = path
    return found


def _identifier_in(directory: Path) -> str:
    return read_model_description(str(directory / "modelDescription.xml")).coSimulation.modelIdentifier


def _glibc_versions(library: Path) -> set:
    dynamic = _run(["objdump", "-T", library]).stdout
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"\bGLIBC_([0-9]+(?:\.[0-9]+)+)\b", dynamic)}


def test_linux64_libraries_need_no_glibc_newer_than_2_17(work, report):
    lines = []
    for identifier, library in _libraries(work, "linux64", ".so").items():
        versions = _glibc_versions(library)
        assert versions, f"{identifier}.so references no GLIBC symbol version: not a glibc build?"
        newest = max(versions)
        lines.append(f"{identifier}.so: GLIBC_{'.'.join(map(str, newest))}")
        too_new = sorted(v for v in versions if v[:2] > MAX_GLIBC)
        assert not too_new, f"{identifier}.so needs {['GLIBC_' + '.'.join(map(str, v)) for v in too_new]}"
    report("newest glibc symbol version (at most 2.17)", "\n".join(lines))


def _imports(dll: Path) -> list:
    return re.findall(r"DLL Name: (\S+)", _run(["objdump", "-p", dll]).stdout)


def _pe_exports(dll: Path) -> set:
    table = _run(["objdump", "-p", dll]).stdout.split("[Ordinal/Name Pointer] Table", 1)
    assert len(table) == 2, f"{dll.name} exports nothing"
    return set(re.findall(r"^\s+\[\s*\d+\] (\S+)$", table[1].split("\n\n", 1)[0], re.MULTILINE))


def _elf_exports(so: Path) -> set:
    nm = _run(["nm", "-D", "--defined-only", so]).stdout
    return {f[-1] for f in map(str.split, nm.splitlines()) if f and f[-1].startswith("fmi2")}


def test_win64_dlls_import_system_dlls_only_and_export_what_linux64_does(work, report):
    lines = []
    linux = _libraries(work, "linux64", ".so")
    for identifier, dll in _libraries(work, "win64", ".dll").items():
        imports = _imports(dll)
        lines.append(f"{identifier}.dll: {', '.join(sorted(set(imports), key=str.lower))}")
        foreign = sorted({name for name in imports if not SYSTEM_DLLS.fullmatch(name)})
        assert not foreign, f"{identifier}.dll imports non-system DLLs {foreign}"
        assert _pe_exports(dll) == _elf_exports(linux[identifier]), identifier
    report("win64 DLL imports", "\n".join(lines))


def test_fmpy_lists_both_platforms_and_validates(estimator_fmu, plant_fmu, venv_bin):
    for fmu in (estimator_fmu, plant_fmu):
        info = _run([venv_bin / "fmpy", "info", fmu]).stdout
        assert re.search(r"^\s*Platforms\s+linux64, win64\s*$", info, re.MULTILINE), info
        validate = _run([venv_bin / "fmpy", "validate", fmu])
        assert "No problems found." in validate.stdout, validate.stdout + validate.stderr


def test_packing_both_platforms_twice_gives_byte_identical_archives(work, estimator_fmu, plant_fmu, fmu_pack, tmp_path):
    for model, fmu in (("estimator", estimator_fmu), ("plant", plant_fmu)):
        identifier = _identifier(fmu)
        so = work / model / "binaries" / "linux64" / f"{identifier}.so"
        dll = work / model / "binaries" / "win64" / f"{identifier}.dll"
        archives = []
        for run, order in (("a", (f"linux64={so}", f"win64={dll}")), ("b", (f"win64={dll}", f"linux64={so}"))):
            out = tmp_path / run / f"{identifier}.fmu"
            params = ["--params", cosim.PARAMS] if model == "estimator" else []
            _run([fmu_pack, "pack", "--model", model, *params, "--library", order[0], "--library", order[1], "--out", out])
            archives.append(out.read_bytes())
        assert archives[0] == archives[1], f"{identifier}: the order of --library changed the archive"
        with zipfile.ZipFile(tmp_path / "a" / f"{identifier}.fmu") as z:
            entries = [(i.filename, i.external_attr >> 16) for i in z.infolist()]
        resources = [("resources/parameters.json", 0o100644)] if model == "estimator" else []
        assert entries == [
            ("modelDescription.xml", 0o100644),
            (f"binaries/linux64/{identifier}.so", 0o100644),
            (f"binaries/win64/{identifier}.dll", 0o100644),
            *resources,
            ("documentation/index.html", 0o100644),
        ], entries
        _run([fmu_pack, "check", "--model", model, tmp_path / "a" / f"{identifier}.fmu"])


# ---- the C master, natively -------------------------------------------------------------------


@pytest.fixture(scope="module")
def linux_run(work) -> dict:
    """The native master's stepwise co-simulation with the linux64 libraries: its CSV."""
    cc = shutil.which("cc") or _tool("gcc", "gcc")
    _run([cc, *CFLAGS, f"-I{HEADERS}", SOURCES / "fmi_master.c", "-ldl", "-o", work / "fmi_master"])
    start = time.monotonic()
    run = _run(["./fmi_master", "plant", "estimator", "stepwise.csv", "linux64.csv"], cwd=work, timeout=300)
    return {"csv": work / "linux64.csv", "stdout": run.stdout, "seconds": time.monotonic() - start}


def _master_checks_held(stdout: str) -> None:
    for line in ("set_fmu_state identical", "deserialized_state identical", "reset_rerun identical", "failures 0"):
        assert line in stdout.splitlines(), stdout


def _same_bits(a: dict, b: dict) -> list:
    """The columns whose values differ in any bit."""
    return [n for n in cosim.COLUMNS if not np.array_equal(np.asarray(a[n]).view(np.uint64), np.asarray(b[n]).view(np.uint64))]


def test_native_master_reproduces_the_fmpy_run_bit_for_bit(linux_run, stepwise, report):
    _master_checks_held(linux_run["stdout"])
    assert "rows 160000" in linux_run["stdout"].splitlines()
    assert _same_bits(cosim.read_csv(linux_run["csv"]), stepwise) == []
    report("C master, linux64 (3 runs of 32 s: run, state round trips, reset)", f"{linux_run['seconds']:.1f} s")


# ---- win64 under wine -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def wine(work):
    """Environment of a headless, non-interactive wine with its prefix cached in
    target/portability/wineprefix; builds the master and the ProcessPrng shim with mingw into
    `work`. Ends the prefix's wineserver afterwards."""
    gcc = _tool(MINGW_GCC, "gcc-mingw-w64-x86-64")
    _tool("wine", "wine and wine64")
    _run([gcc, *CFLAGS, "-D__USE_MINGW_ANSI_STDIO=1", f"-I{HEADERS}", SOURCES / "fmi_master.c", "-o", work / "fmi_master.exe"])
    # bookworm's wine 8.0 has no bcryptprimitives.dll, whose ProcessPrng Rust's std imports.
    _run([gcc, *CFLAGS, "-shared", SOURCES / "bcryptprimitives.c", "-ladvapi32", "-o", work / "bcryptprimitives.dll"])
    prefix = CACHE / "wineprefix"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(WINEPREFIX=str(prefix), WINEARCH="win64", WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=")
    boot = None
    if not (prefix / ".complete").exists():
        shutil.rmtree(prefix, ignore_errors=True)
        prefix.parent.mkdir(parents=True, exist_ok=True)
        start = time.monotonic()
        _run(["wineboot", "-i"], env=env, timeout=600)
        _run(["wineserver", "-w"], env=env, timeout=120)
        boot = time.monotonic() - start
        (prefix / ".complete").write_text(f"wineboot -i: {boot:.1f} s\n")
    try:
        yield {"env": env, "boot_seconds": boot}
    finally:
        subprocess.run(["wineserver", "-k"], env=env, capture_output=True)


def test_win64_master_under_wine_cosimulates_like_linux64(work, wine, linux_run, report):
    start = time.monotonic()
    run = _run(["wine", "fmi_master.exe", "plant", "estimator", "stepwise.csv", "win64.csv"], cwd=work, env=wine["env"], timeout=600)
    seconds = time.monotonic() - start
    _master_checks_held(run.stdout)
    uri = re.search(r"^plant_resource_uri (\S+)$", run.stdout, re.MULTILINE).group(1)
    assert re.fullmatch(r"file:///[A-Z]:/.*/plant/resources", uri), uri
    boot = wine["boot_seconds"]
    report(
        "wine (headless) with the win64 DLLs",
        (f"wineboot -i {boot:.1f} s (cold prefix)\n" if boot is not None else "wineboot: prefix cached\n")
        + f"C master, 3 runs of 32 s: {seconds:.1f} s",
    )
    # The plant takes its transcendental functions from the libm crate: byte-identical.
    assert filecmp.cmp(work / "win64.csv", linux_run["csv"], shallow=False)


def test_win64_estimator_replays_the_linux64_run_byte_for_byte(work, wine, linux_run):
    run = _run(["wine", "fmi_master.exe", "--replay", "estimator", "linux64.csv", "replay-win64.csv"], cwd=work, env=wine["env"], timeout=600)
    assert "failures 0" in run.stdout.splitlines(), run.stdout
    assert filecmp.cmp(work / "replay-win64.csv", linux_run["csv"], shallow=False)


# ---- linux64 in an old userland ---------------------------------------------------------------


def debian_mirror() -> str:
    """The Debian mirror of the machine's apt sources (one-line and deb822 formats)."""
    files = [Path("/etc/apt/sources.list"), *sorted(Path("/etc/apt/sources.list.d").glob("*.list"))]
    for path in files:
        for line in path.read_text().splitlines() if path.is_file() else ():
            m = re.match(r"\s*deb\s+(?:\[[^]]*\]\s+)?(\S+)\s+(\S+)", line)
            if m and "security" not in m.group(2) and "/debian" in m.group(1):
                return m.group(1)
    for path in sorted(Path("/etc/apt/sources.list.d").glob("*.sources")):
        for stanza in re.split(r"\n\s*\n", path.read_text()):
            fields = dict(re.findall(r"^(\w[\w-]*):\s*(.*)$", stanza, re.MULTILINE))
            if "deb" in fields.get("Types", "").split() and fields.get("Enabled", "yes") != "no":
                suites = fields.get("Suites", "").split()
                uris = [u for u in fields.get("URIs", "").split() if "/debian" in u]
                if uris and any("security" not in s for s in suites):
                    return uris[0]
    pytest.fail("no Debian mirror in /etc/apt/sources.list*", pytrace=False)


@pytest.fixture(scope="module")
def old_root() -> dict:
    """A Debian bullseye root with gcc (glibc 2.31), made by debootstrap from the machine's
    mirror and cached in target/portability/bullseye. Nothing is mounted in it."""
    debootstrap = _tool("debootstrap", "debootstrap")
    if os.geteuid() != 0:
        pytest.fail("debootstrap and chroot need root", pytrace=False)
    root = CACHE / OLD_RELEASE
    made = None
    if not (root / ".complete").exists():
        tmp = CACHE / f"{OLD_RELEASE}.tmp"
        for d in (root, tmp):
            shutil.rmtree(d, ignore_errors=True)
        CACHE.mkdir(parents=True, exist_ok=True)
        mirror = debian_mirror()
        start = time.monotonic()
        run = subprocess.run(
            [debootstrap, "--variant=minbase", "--include=gcc,libc6-dev", OLD_RELEASE, tmp, mirror],
            capture_output=True, text=True, timeout=1800,
        )
        if run.returncode != 0:
            errors = [l for l in (run.stdout + run.stderr).splitlines() if l.startswith(("E:", "W:"))]
            pytest.fail(f"debootstrap {OLD_RELEASE} from {mirror} failed: {errors or run.stderr[-2000:]}", pytrace=False)
        made = time.monotonic() - start
        for deb in (tmp / "var" / "cache" / "apt" / "archives").glob("*.deb"):
            deb.unlink()
        (tmp / ".complete").write_text(f"debootstrap {OLD_RELEASE}: {made:.0f} s\n")
        tmp.rename(root)
    return {"root": root, "seconds": made}


def _in_root(root: Path, script: str) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "LC_ALL": "C", "HOME": "/root"}
    return _run(["chroot", root, "/bin/sh", "-ec", script], env=env, timeout=600)


def test_old_userland_runs_the_linux64_fmus_bit_for_bit(work, old_root, linux_run, report):
    root = old_root["root"]
    inside = root / "work"
    shutil.rmtree(inside, ignore_errors=True)
    (inside / "include").mkdir(parents=True)
    for header in HEADERS.glob("fmi2*.h"):
        shutil.copy(header, inside / "include")
    shutil.copy(SOURCES / "fmi_master.c", inside)
    shutil.copy(work / "stepwise.csv", inside)
    for name in ("plant", "estimator"):
        shutil.copytree(work / name, inside / name)
    glibc = _in_root(root, "ldd --version").stdout.splitlines()[0]
    assert re.search(r"\b2\.(\d+)$", glibc) and int(re.search(r"\b2\.(\d+)$", glibc).group(1)) <= 31, glibc
    start = time.monotonic()
    run = _in_root(
        root,
        f"cd /work && gcc {' '.join(CFLAGS)} -Iinclude fmi_master.c -ldl -o fmi_master"
        " && ./fmi_master plant estimator stepwise.csv old.csv",
    )
    seconds = time.monotonic() - start
    _master_checks_held(run.stdout)
    assert filecmp.cmp(inside / "old.csv", linux_run["csv"], shallow=False), "bullseye run differs from the host's"
    size = subprocess.run(["du", "-sh", root], capture_output=True, text=True).stdout.split()[0]
    made = old_root["seconds"]
    report(
        f"Debian {OLD_RELEASE} root ({glibc})",
        (f"debootstrap {made:.0f} s (cold), " if made is not None else "cached, ")
        + f"{size}; gcc + C master run {seconds:.1f} s; CSV byte-identical to the host's",
    )
    shutil.rmtree(inside, ignore_errors=True)
