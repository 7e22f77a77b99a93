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
bound asserted below, whatever the estimator's tuning.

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
    from libcosimpy.CosimEnums import CosimExecutionState, CosimVariableType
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

    # The demand is piecewise constant: override it at each change, simulate to the next.
    changes = [0, *(np.flatnonzero(np.diff(demand)) + 1), n]
    demand_vr = vr[plant]["force_demand"]
    assert execution.real_initial_value(plant, demand_vr, float(demand[0]))
    for k, end in zip(changes[:-1], changes[1:]):
        assert override.slave_real_values(plant, [demand_vr], [float(demand[k])])
        assert execution.simulate_until(end * H_NS)
    status = execution.status()
    assert status.current_time == n * H_NS and status.state != CosimExecutionState.ERROR.value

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
    step by step with the demand on its force_demand input."""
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

    demand = cosim.profile("stepwise")
    n = len(demand)
    names = ["clamp_force_exact", "motor_angle", "motor_current_q", *ESTIMATES]
    log = []
    rows = np.empty((n + 1, len(names)))
    with cosim.Slave(container, "bench", logger=lambda *entry: log.append(entry)) as bench:
        inputs = bench.reals(["force_demand", "force_feedback"])
        outputs = bench.reals(names)
        rows[0] = outputs.get()
        for k in range(n):
            inputs.set(demand[k], 0.0)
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


def test_fmpy_ssp_runner_on_the_shipped_ssp_matches_fmpy(stepwise, delayed, bench_ssp, record_property):
    """fmpy's SSP runner on the same archive (after reading it against the SSP 1.0 schema).
    It applies every connection after the step, the one from the system input force_demand
    too, so the demand of step k must be on the input at step k - 1: the input function looks
    one step ahead (the demand at t = 0 is 0, the connectors' start value). Its row at t_k
    holds the values after the step: plant outputs at t_k+1, estimates from the inputs at t_k."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(bench_ssp))  # validates against the schema
    assert [c.name for c in ssd.system.elements] == ["plant", "estimator"]
    demand = cosim.profile("stepwise")
    n = int(round(SSP_RUNNER_SECONDS / cosim.H))
    assert demand[0] == 0.0

    def ahead(t: float) -> float:
        return float(demand[min(int(round(t / cosim.H)) + 1, n - 1)])

    result = simulate_ssp(str(bench_ssp), stop_time=n * cosim.H, step_size=cosim.H, input={"force_demand": ahead})
    assert len(result) >= n - 1  # its time accumulates h: the last row may be one more
    recording = {name: np.concatenate([[stepwise[name][0]], result[name][: n - 1]]) for name in ("motor_angle", "motor_current_q")}
    recording["clamp_force"] = np.concatenate([[stepwise["clamp_force"][0]], result["clamp_force_exact"][: n - 1]])
    for name in ESTIMATES:
        recording[name] = np.concatenate([[delayed[name][0]], result[name][: n - 1]])
    outcome = check_against_fmpy(recording, stepwise, delayed, "fmpy SSP", n)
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
