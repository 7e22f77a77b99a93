"""Benchmark: 32 s of `stepwise` co-simulation (plant + estimator, 160,000 steps of 0.2 ms),
natively (`virtual-bench record`, the Rust bench loop) and through fmpy (harness/cosim.py, the two
FMUs). Not a test (pytest does not collect it); run from the repository root:

    .venv/bin/python -m harness.bench_cosim [--repeat N]

Native figures: the wall time of the whole command (process start, co-simulation, CSV write)
and the co-simulation alone as the command reports it. fmpy figure: `cosim.cosimulate` on the
profile fetched beforehand (FMU extraction and instantiation included). Best of N runs each.
"""

import argparse
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from harness import cosim

PROFILE = "stepwise"


def native(out: Path) -> tuple[float, float]:
    """(wall time of `virtual-bench record`, co-simulation time it reports) [s]."""
    start = time.perf_counter()
    run = subprocess.run(
        [cosim.require(cosim.VIRTUAL_BENCH), "record", PROFILE, "--out", out], check=True, capture_output=True, text=True
    )
    wall = time.perf_counter() - start
    match = re.search(r"co-simulated in ([0-9.]+) s", run.stderr)
    if match is None:
        raise RuntimeError(f"unexpected virtual-bench output: {run.stderr!r}")
    return wall, float(match.group(1))


def fmpy(demand) -> float:
    start = time.perf_counter()
    cosim.cosimulate(demand)
    return time.perf_counter() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m harness.bench_cosim", description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs of each (best is reported)")
    args = parser.parse_args(argv)
    demand = cosim.profile(PROFILE)
    with tempfile.TemporaryDirectory() as tmp:
        natives = [native(Path(tmp) / "native.csv") for _ in range(args.repeat)]
    fmpys = [fmpy(demand) for _ in range(args.repeat)]
    wall, loop = min(w for w, _ in natives), min(s for _, s in natives)
    best = min(fmpys)
    print(f"{PROFILE}: {len(demand)} steps of {cosim.H * 1e3:g} ms ({len(demand) * cosim.H:g} s), best of {args.repeat}")
    print(f"{'native virtual-bench record, whole command':<44}{wall:8.3f} s")
    print(f"{'native co-simulation loop alone':<44}{loop:8.3f} s   ({loop / len(demand) * 1e6:.2f} us/step)")
    print(f"{'fmpy FMU2Slave co-simulation':<44}{best:8.3f} s   ({best / len(demand) * 1e6:.2f} us/step)")
    print(f"{'ratio fmpy / native command':<44}{best / wall:8.1f}")
    print(f"{'ratio fmpy / native loop':<44}{best / loop:8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
