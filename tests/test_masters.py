"""The plant + estimator bench under independent FMI masters, against the fmpy run of
harness/cosim.py (the `stepwise` fixture: 32 s, h = 0.2 ms):

- libcosim (libcosimpy, the Open Simulation Platform's co-simulation library on FMI Library),
  the two FMUs connected through its API;
- an FMU container (fmu-manipulation-toolbox's fmucontainer) built from the SSP system shipped
  in tests/systems/EmbBench.ssd, simulated as one FMU;
- fmpy's SSP runner on the same SSP archive.

Why the masters differ from the fmpy harness by exactly one sample. The harness reads the
plant's outputs at t_k, sets them on the estimator, steps the estimator over [t_k, t_k+1] and
records its outputs in the row of t_k, next to the plant's exact force at t_k. A master that
steps all FMUs together (Jacobi: libcosim, the container, fmpy's SSP runner) also feeds the
estimator the plant's outputs at t_k for its step over [t_k, t_k+1], but it can only show the
result at t_k+1, next to the plant's exact force at t_k+1. Everything else is the same: the
plant sees the same demand at the same steps, so its trajectory is the same bit for bit, and
the estimator sees the same input samples. Each master's estimate series is therefore the
fmpy estimate series delayed by one sample (the first sample being the estimator's output
after initialization), bit for bit, and its RMSE against the exact force is the RMSE of that
delayed series: a numpy computation on the fmpy run predicts it exactly. By the triangle
inequality of the RMS norm, the RMSE of the delayed series differs from the fmpy RMSE by at
most the RMS of (delayed - undelayed), that is of the estimate's one-sample increments: the
bound asserted below, whatever the estimator's tuning. (fmpy's SSP runner alone feeds the
estimator a different first sample, its connectors' start values: see its test.)

    python -m tests.test_masters OUT.ssp   # packs the SSP archive (system + the built FMUs)
"""

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness import cosim

SYSTEM = Path(__file__).resolve().parent / "systems" / "EmbBench.ssd"
H_NS = 200_000
"""The communication step in nanoseconds (libcosim's time unit): exactly cosim.H."""
assert H_NS * 1e-9 == cosim.H

ESTIMATES = {"clamp_force_estimate": "clamp_force", "clamp_force_stiffness": "clamp_force_stiffness", "clamp_force_torque": "clamp_force_torque"}
"""The three estimates: recording name -> estimator variable."""
PLANT_SIGNALS = ("clamp_force", "motor_angle", "motor_current_q")


def pack_ssp(out: Path) -> Path:
    """The SSP archive users of SSP tools open: tests/systems/EmbBench.ssd as
    SystemStructure.ssd and the two built FMUs under resources/."""
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(SYSTEM, "SystemStructure.ssd")
        z.write(cosim.require(cosim.PLANT_FMU), "resources/EmbPlant.fmu")
        z.write(cosim.require(cosim.ESTIMATOR_FMU), "resources/EmbForceEstimator.fmu")
    return out


def rmse(estimate, exact) -> float:
    return float(np.sqrt(np.mean((np.asarray(estimate) - np.asarray(exact)) ** 2)))


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@pytest.fixture(scope="session")
def initial_estimates(estimator_fmu) -> dict:
    """The estimator's outputs right after initialization (what a Jacobi master shows at t = 0)."""
    with cosim.Slave(estimator_fmu, "initial") as e:
        values = e.reals(list(ESTIMATES.values())).get()
    return dict(zip(ESTIMATES, values))


@pytest.fixture(scope="session")
def delayed(stepwise, initial_estimates) -> dict:
    """The fmpy run with each estimate delayed by one sample: what a Jacobi master records."""
    return {name: np.concatenate([[initial_estimates[name]], stepwise[name][:-1]]) for name in ESTIMATES}


@pytest.fixture(scope="session")
def bench_ssp(tmp_path_factory) -> Path:
    return pack_ssp(tmp_path_factory.mktemp("ssp") / "EmbBench.ssp")


def simulate_demand(execution, override, plant: int, demand_vr: int, demand) -> None:
    """libcosim over the whole piecewise-constant `demand` (one value per step of H_NS): the
    plant's input overridden at each change, simulated to the next; ends at len(demand) steps."""
    from libcosimpy.CosimEnums import CosimExecutionState

    n = len(demand)
    changes = [0, *(np.flatnonzero(np.diff(demand)) + 1), n]
    assert execution.real_initial_value(plant, demand_vr, float(demand[0]))
    for k, end in zip(changes[:-1], changes[1:]):
        assert override.slave_real_values(plant, [demand_vr], [float(demand[k])])
        assert execution.simulate_until(end * H_NS)
    status = execution.status()
    assert status.current_time == n * H_NS and status.state != CosimExecutionState.ERROR.value


def check_against_fmpy(recording: dict, stepwise: dict, delayed: dict, master: str, n: int | None = None) -> dict:
    """A master's recording ({signal: array over steps 0..n-1}, the plant's exact force as
    `clamp_force`) against the first n samples of the fmpy run (all by default): plant bit
    for bit, estimates the delayed fmpy estimates bit for bit, RMSE equal to the delayed
    prediction and within the delay bound of the fmpy RMSE. Returns the RMSE per estimate."""
    n = len(stepwise["time"]) if n is None else n
    stepwise = {name: stepwise[name][:n] for name in (*PLANT_SIGNALS, *ESTIMATES)}
    delayed = {name: delayed[name][:n] for name in ESTIMATES}
    for name in PLANT_SIGNALS:
        assert len(recording[name]) == n, (master, name, len(recording[name]))
        mismatch = np.flatnonzero(bits(recording[name]) != bits(stepwise[name]))
        assert mismatch.size == 0, f"{master} {name}: differs from the fmpy run first at sample {mismatch[0]}"
    exact = stepwise["clamp_force"]
    result = {}
    for name in ESTIMATES:
        ours = recording[name]
        mismatch = np.flatnonzero(bits(ours) != bits(delayed[name]))
        assert mismatch.size == 0, f"{master} {name}: differs from the delayed fmpy run first at sample {mismatch[0]}"
        ours_rmse, fmpy_rmse, predicted = rmse(ours, exact), rmse(stepwise[name], exact), rmse(delayed[name], exact)
        bound = rmse(delayed[name], stepwise[name])  # RMS of the one-sample increments
        assert ours_rmse == predicted, (master, name)
        assert abs(ours_rmse - fmpy_rmse) <= bound, (master, name, ours_rmse, fmpy_rmse, bound)
        result[name] = ours_rmse
        print(f"{master:>12} {name:<22} RMSE {ours_rmse:10.3f} N (fmpy {fmpy_rmse:10.3f} N, |diff| {abs(ours_rmse - fmpy_rmse):7.3f} <= bound {bound:8.3f} N)")
    return result


def test_libcosim_runs_the_bench_within_its_one_step_delay(stepwise, delayed, estimator_fmu, plant_fmu, record_property):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    demand = cosim.profile("stepwise")
    n = len(demand)
    execution = CosimExecution.from_step_size(H_NS)
    plant = execution.add_local_slave(CosimLocalSlave(str(plant_fmu), "plant"))
    estimator = execution.add_local_slave(CosimLocalSlave(str(estimator_fmu), "estimator"))
    vr = {i: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for i in (plant, estimator)}
    for name in ("motor_angle", "motor_current_q"):
        assert execution.connect_real_variables(plant, vr[plant][name], estimator, vr[estimator][name]) == 0  # C status
    override = CosimManipulator.create_override()
    assert execution.add_manipulator(override)
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    assert execution.add_observer(observer)
    observed = [(plant, name) for name in PLANT_SIGNALS] + [(estimator, name) for name in ESTIMATES.values()]
    for slave, name in observed:
        assert observer.start_time_series(slave, vr[slave][name], CosimVariableType.REAL)

    simulate_demand(execution, override, plant, vr[plant]["force_demand"], demand)

    recording = {}
    for slave, name in observed:
        # Steps 0..n are stored; the wrapper trims one sample per step number 0 it reads, so
        # asking for n + 1 from step 0 gives steps 0..n-1, the rows of the fmpy run.
        times, steps, values = observer.time_series_real_samples(slave, vr[slave][name], 0, n + 1)
        assert list(steps[:2]) == [0, 1] and len(values) == n, (name, len(values))
        assert times[1] == H_NS
        key = name if slave == plant else {v: k for k, v in ESTIMATES.items()}[name]
        recording[key] = np.array(values)
    result = check_against_fmpy(recording, stepwise, delayed, "libcosim")
    record_property("rmse", result)


def test_fmu_container_built_from_the_shipped_ssp_matches_fmpy(stepwise, delayed, bench_ssp, venv_bin, record_property):
    """fmucontainer turns the SSP archive into one FMU (default mode: the embedded FMUs step
    together, connections carry the previous step's values); fmpy then runs the container
    step by step with the demand on its force_demand input and the profile's vehicle speed
    on its vehicle_speed input (0 throughout stepwise), as the fmpy harness sets them."""
    work = bench_ssp.parent
    run = subprocess.run(
        [venv_bin / "fmucontainer", "-container", f"{bench_ssp.name}:{cosim.H}"], cwd=work, capture_output=True, text=True
    )
    output = run.stdout + run.stderr
    assert run.returncode == 0, output
    # Unconnected outputs are only warnings; an unconnected input would be an ERROR line.
    assert not [line for line in output.splitlines() if line.startswith(("ERROR", "FATAL"))], output
    container = work / "EmbBench.fmu"
    assert container.exists(), output

    table = cosim.profile_table("stepwise")
    demand, speed = table[:, 1], table[:, 2]
    n = len(demand)
    names = ["clamp_force_exact", "motor_angle", "motor_current_q", *ESTIMATES]
    log = []
    rows = np.empty((n + 1, len(names)))
    with cosim.Slave(container, "bench", logger=lambda *entry: log.append(entry)) as bench:
        inputs = bench.reals(["force_demand", "force_feedback", "vehicle_speed"])
        outputs = bench.reals(names)
        rows[0] = outputs.get()
        for k in range(n):
            inputs.set(demand[k], 0.0, speed[k])
            assert bench.do_step(k * cosim.H, cosim.H) == 0
            rows[k + 1] = outputs.get()
    columns = dict(zip(names, rows.T))
    # Row j: after j container steps, plant outputs at t_j.
    recording = {"clamp_force": columns["clamp_force_exact"][:n]}
    recording.update({name: columns[name][:n] for name in ("motor_angle", "motor_current_q", *ESTIMATES)})
    result = check_against_fmpy(recording, stepwise, delayed, "fmucontainer")
    record_property("rmse", result)


SSP_RUNNER_SECONDS = 32.0
"""How much of the profile fmpy's SSP runner simulates: all of it. The runner computes time as
t += h, which drifts from k*h by ~1e-10 s over the 32 s; the plant's grid tolerance (1e-3 of
its internal step) absorbs that, so the run stays on the same internal steps as fmpy's."""

SSP_RUNNER_RECONVERGED = 1_000
"""The sample by which the SSP runner's estimates must equal the delayed fmpy run bit for bit
again (measured: from sample 461, 92 ms; see the test)."""


@pytest.fixture(scope="session")
def fed_start_values(stepwise, estimator_fmu) -> dict:
    """The estimator FMU alone (`cosim.run_estimator`, the harness's calls) on the fmpy run's
    input samples, the first replaced by (0.0, 0.0), fmpy's SSP runner's connector start values.
    Fed the unchanged samples, the same call gives the fmpy run's estimates bit for bit."""
    angle, current = stepwise["motor_angle"].copy(), stepwise["motor_current_q"].copy()
    angle[0] = current[0] = 0.0
    return cosim.run_estimator(estimator_fmu, angle, current, cosim.H)


def test_fmpy_ssp_runner_on_the_shipped_ssp_matches_fmpy(stepwise, delayed, initial_estimates, fed_start_values, bench_ssp, report, record_property):
    """fmpy's SSP runner on the same archive (after reading it against the SSP 1.0 schema).
    It applies every connection after the step, the ones from the system inputs force_demand
    and vehicle_speed too, so the values of step k must be on the inputs at step k - 1: the
    input functions look one step ahead (at t = 0 both are 0, the connectors' start value).
    Its row at t_k holds the values after the step: plant outputs at t_k+1, estimates from the
    estimator's inputs of step k.

    Those inputs are the plant's outputs at t_k, the fmpy run's samples, for every k >= 1 (the
    connection carries the plant's outputs after step k - 1), but at k = 0 they are the
    connectors' start values, 0.0 and 0.0 (the runner sets every connector to 0.0 before the
    first step). The plant, whose q-current reads -0.01953125 A at t = 0 (one LSB of its 12-bit
    +-40 A ADC; the angle reads 0.0), differs there. The estimator's differentiator starts at
    rest on its first sample, so the current low-pass starts 0.0195 A off and the torque and
    fused estimates differ until that transient has decayed below rounding: measured, they equal
    the delayed fmpy run bit for bit again from sample 461 (92 ms) on, the largest difference
    before being 22.4 N (torque) and 3.92 N (fused); the stiffness estimate, a function of the
    angle alone, never differs. (The differentiator's interpolation between samples plays no
    part: with w_c = 600 rad/s it takes one substep at h = Ts.)

    Checked, exactly: the runner's estimator inputs at steps 1..n-1 are the fmpy run's samples
    bit for bit; its estimates are, bit for bit over all samples, the estimator FMU's outputs fed
    those samples after (0.0, 0.0), delayed by one sample (`check_against_fmpy` with that
    series, its RMSE predicted exactly and within the triangle bound of the fmpy RMSE); and from
    a sample no later than SSP_RUNNER_RECONVERGED on they are the delayed fmpy run's bit for bit."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(bench_ssp))  # validates against the schema
    assert [c.name for c in ssd.system.elements] == ["plant", "estimator"]
    table = cosim.profile_table("stepwise")
    demand, speed = table[:, 1], table[:, 2]
    n = int(round(SSP_RUNNER_SECONDS / cosim.H))
    assert demand[0] == 0.0 and speed[0] == 0.0

    def ahead(series):
        return lambda t: float(series[min(int(round(t / cosim.H)) + 1, n - 1)])

    result = simulate_ssp(
        str(bench_ssp), stop_time=n * cosim.H, step_size=cosim.H, input={"force_demand": ahead(demand), "vehicle_speed": ahead(speed)}
    )
    assert len(result) >= n - 1  # its time accumulates h: the last row may be one more
    for name in ("motor_angle", "motor_current_q"):
        # After step k (row k) the connection holds the estimator's input of step k + 1.
        mismatch = np.flatnonzero(bits(result[f"estimator.{name}"][: n - 1]) != bits(stepwise[name][1:n]))
        assert mismatch.size == 0, f"fmpy SSP estimator.{name}: not the fmpy run's sample {mismatch[0] + 1}"
    assert (stepwise["motor_angle"][0], stepwise["motor_current_q"][0]) == (0.0, -0.01953125)

    recording = {name: np.concatenate([[stepwise[name][0]], result[name][: n - 1]]) for name in ("motor_angle", "motor_current_q")}
    recording["clamp_force"] = np.concatenate([[stepwise["clamp_force"][0]], result["clamp_force_exact"][: n - 1]])
    for name in ESTIMATES:
        recording[name] = np.concatenate([[delayed[name][0]], result[name][: n - 1]])
    delayed_fed = {name: np.concatenate([[initial_estimates[name]], fed_start_values[var][:-1]]) for name, var in ESTIMATES.items()}
    outcome = check_against_fmpy(recording, stepwise, delayed_fed, "fmpy SSP", n)

    lines, first_equal = [], {}
    for name in ESTIMATES:
        ours, theirs = recording[name], delayed[name][:n]
        mismatch = np.flatnonzero(bits(ours) != bits(theirs))
        first_equal[name] = 0 if mismatch.size == 0 else int(mismatch[-1]) + 1
        assert first_equal[name] <= SSP_RUNNER_RECONVERGED, (name, first_equal[name])
        largest = float(np.max(np.abs(ours - theirs)))
        lines.append(f"{name:<22} = delayed fmpy run bit for bit from sample {first_equal[name]} on; largest difference before {largest:.3g} N")
    assert first_equal["clamp_force_stiffness"] == 0  # the angle alone, 0.0 at t = 0 in both
    report("fmpy SSP runner, first sample (0, 0) instead of the plant's outputs at t = 0", "\n".join(lines))
    record_property("rmse", outcome)


def test_the_shipped_system_names_the_variables_of_the_fmus(bench_ssp, estimator_fmu, plant_fmu):
    """Every connector of a component in EmbBench.ssd is a variable of that FMU with the same
    causality, so the file stays valid as the FMUs change."""
    from fmpy import read_model_description
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(bench_ssp))
    fmus = {"plant": plant_fmu, "estimator": estimator_fmu}
    for component in ssd.system.elements:
        variables = {v.name: v for v in read_model_description(str(fmus[component.name])).modelVariables}
        for connector in component.connectors:
            assert connector.name in variables, (component.name, connector.name)
            assert variables[connector.name].causality == connector.kind, (component.name, connector.name)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m tests.test_masters OUT.ssp")
    print(pack_ssp(Path(sys.argv[1])))
