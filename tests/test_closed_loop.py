"""Sensorless operation: the plant's force loop closed on the estimator's fused clamp_force,
judged on the exact force against the demand beside the loop closed on the force sensor
(harness/closed_loop.py defines the metrics), under fmpy (harness order) and under libcosim
loading the shipped SSP system tests/systems/EmbSensorless.ssd (its own bindings of the
plant's feedback_source and the estimator's process_noise, one step more of loop delay: a
Jacobi master).

    python -m tests.test_closed_loop OUT.ssp   # packs the SSP archive (system + the built FMUs)
"""

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness import closed_loop, cosim
from tests.test_masters import H_NS, simulate_demand

RMSE_RATIO = 1.2
"""Sensorless tracking RMSE at most this times the sensor loop's."""
PEAK_RATIO = 1.1
"""Peak exact force at most this times the largest demand."""


def pack_ssp(out: Path) -> Path:
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.write(closed_loop.SYSTEM, "SystemStructure.ssd")
        z.write(cosim.require(cosim.PLANT_FMU), "resources/EmbPlant.fmu")
        z.write(cosim.require(cosim.ESTIMATOR_FMU), "resources/EmbForceEstimator.fmu")
    return out


@pytest.fixture(scope="session")
def loops(estimator_fmu, plant_fmu) -> dict:
    """{(profile, loop): tracking metrics} of both loops on every profile, under fmpy."""
    return closed_loop.measure()


SENSORLESS_RMSE_FAILS = {
    "random": "the loop tracks the estimate, and the estimator's own error on random (README"
    " results) is larger than the sensor loop's tracking error (the ratio: README, Sensorless)",
}


@pytest.mark.parametrize(
    "profile",
    [
        pytest.param(p, marks=pytest.mark.xfail(strict=True, reason=SENSORLESS_RMSE_FAILS[p]))
        if p in SENSORLESS_RMSE_FAILS
        else p
        for p in closed_loop.PROFILES
    ],
)
def test_sensorless_tracks_the_demand_like_the_sensor_loop(loops, profile, report):
    sensor, sensorless = loops[profile, "force sensor"], loops[profile, "estimate"]
    if profile == closed_loop.PROFILES[0]:
        report("closed loop (fmpy, h = 0.2 ms)", closed_loop.table(loops))
    assert sensorless["peak_ratio"] <= PEAK_RATIO, sensorless["peak_ratio"]
    assert sensor["peak_ratio"] <= PEAK_RATIO, sensor["peak_ratio"]
    assert sensorless["rmse"] <= RMSE_RATIO * sensor["rmse"], (sensorless["rmse"], sensor["rmse"])


@pytest.mark.parametrize("profile", closed_loop.PROFILES)
def test_no_sensor_fault_is_reported_on_either_loop(loops, profile):
    """Fault-free: the estimator's fault_status stays 0 throughout, so the plant's encoder-fault
    mode (sensor_fault_status) never acts on the loop on the estimate."""
    for loop in ("force sensor", "estimate"):
        assert loops[profile, loop]["fault_alarms"] == 0, loop


@pytest.mark.parametrize("profile", ["stepwise", "abs", "panic"])
def test_the_estimate_adds_no_limit_cycle_in_holds(loops, profile):
    """In the second half of each hold the rotor reverses no more often with the loop on the
    estimate than on the force sensor (the plant's PI hold hunts inside the stiction band on its
    own sensor: hold_mode 0, docs/plant.md)."""
    assert loops[profile, "estimate"]["hold_reversals"] <= loops[profile, "force sensor"]["hold_reversals"]


def run_libcosim(tmp_path: Path, demand: np.ndarray, plant_start: dict | None = None) -> tuple:
    """`demand` on the shipped SSP system under libcosim, the plant's parameters `plant_start`
    (name -> value) set as initial values: (tracking metrics, the plant's feedback_source after
    the run)."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    with zipfile.ZipFile(pack_ssp(tmp_path / "EmbSensorless.ssp")) as z:
        z.extractall(tmp_path / "ssp")
    execution = CosimExecution.from_ssp_file(str(tmp_path / "ssp"), step_size=H_NS)
    slaves = {info.name.decode(): info.index for info in execution.slave_infos()}
    plant, estimator = slaves["plant"], slaves["estimator"]
    vr = {i: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for i in (plant, estimator)}
    for name, value in (plant_start or {}).items():
        set_initial = execution.integer_initial_value if isinstance(value, int) else execution.real_initial_value
        assert set_initial(plant, vr[plant][name], value), name
    n = len(demand)
    override = CosimManipulator.create_override()
    assert execution.add_manipulator(override)
    series = CosimObserver.create_time_series(buffer_size=n + 1)
    last = CosimObserver.create_last_value()
    assert execution.add_observer(series) and execution.add_observer(last)
    observed = {"clamp_force": (plant, "clamp_force"), "motor_speed": (plant, "motor_speed"), "clamp_force_estimate": (estimator, "clamp_force")}
    for slave, name in observed.values():
        assert series.start_time_series(slave, vr[slave][name], CosimVariableType.REAL)
    simulate_demand(execution, override, plant, vr[plant]["force_demand"], demand)
    feedback_source = last.last_integer_values(plant, [vr[plant]["feedback_source"]])
    recording = {"force_demand": demand}
    for key, (slave, name) in observed.items():
        _times, steps, values = series.time_series_real_samples(slave, vr[slave][name], 0, n + 1)
        assert len(values) == n, (name, len(values))
        recording[key] = np.array(values)
    # Row k of a Jacobi master holds the values after step k: the demand of step k - 1.
    recording["force_demand"] = np.concatenate([[0.0], demand[:-1]])
    return closed_loop.tracking(recording), feedback_source


@pytest.fixture(scope="session")
def libcosim_run(tmp_path_factory):
    """The stepwise run of the shipped SSP system under libcosim."""
    return run_libcosim(tmp_path_factory.mktemp("sensorless"), cosim.profile("stepwise"))


def test_libcosim_closes_the_loop_from_the_shipped_ssp(libcosim_run, loops, report):
    ours, feedback_source = libcosim_run
    # The system's own parameter binding switched the plant to the external feedback.
    assert feedback_source == [1]
    sensor = loops["stepwise", "force sensor"]
    report("closed loop under libcosim (SSP, stepwise)", closed_loop.table({("stepwise", "estimate, libcosim"): ours}))
    assert ours["rmse"] <= RMSE_RATIO * sensor["rmse"], (ours["rmse"], sensor["rmse"])
    assert ours["peak_ratio"] <= PEAK_RATIO


def test_the_delayed_fmpy_loop_is_the_libcosim_loop(libcosim_run):
    """The fmpy loop with the estimate one step late and the system's process_noise
    (docs/compatibility.md) stands for a Jacobi master: libcosim's run on the shipped SSP
    system gives its figures."""
    ours = libcosim_run[0]
    emulated = closed_loop.measure_jacobi()["stepwise", closed_loop.JACOBI_SYSTEM_RUN]
    assert ours["rmse"] == pytest.approx(emulated["rmse"], rel=0.01)
    assert ours["hold_reversals"] == pytest.approx(emulated["hold_reversals"], rel=0.1)


def test_libcosim_loop_on_the_estimate_adds_no_limit_cycle(libcosim_run, loops):
    """With the system's process_noise binding; with the calibrated one the delayed loop hunts
    in the 500 N holds (docs/compatibility.md)."""
    assert libcosim_run[0]["hold_reversals"] <= loops["stepwise", "force sensor"]["hold_reversals"]
    hunting = closed_loop.measure_jacobi()["stepwise", "estimate, one step more"]
    assert hunting["hold_reversals"] > loops["stepwise", "force sensor"]["hold_reversals"]


def test_the_shipped_ssp_is_valid_and_binds_both_parameters(tmp_path, estimator_fmu, plant_fmu):
    """fmpy reads the system against the SSP 1.0 schema; its bindings are the plant's
    feedback_source and the estimator's process_noise of the Jacobi figures."""
    from fmpy.ssp.ssd import read_ssd

    ssd = read_ssd(str(pack_ssp(tmp_path / "EmbSensorless.ssp")))  # validates against the schema
    bound = {
        (c.name, p.name): float(p.value)
        for c in ssd.system.elements
        for b in c.parameterBindings
        for s in b.parameterValues
        for p in s.parameters
    }
    assert bound == {("plant", "feedback_source"): 1.0, ("estimator", "process_noise"): closed_loop.JACOBI_PROCESS_NOISE}


def test_libcosim_carries_the_encoder_fault_to_the_plant(tmp_path, estimator_fmu, plant_fmu):
    """The frozen encoder of the closed-loop fault runs (docs/faults.md) on the shipped SSP
    system under libcosim: the system's fault_status connection reaches the plant, which stays
    controllable (unreported, the same fault peaks above the target: test_fault_closed_loop)."""
    ours, _ = run_libcosim(tmp_path, closed_loop.fault_demand(), closed_loop.fault_parameters(7))
    assert ours["peak_ratio"] <= closed_loop.FAULT_PEAK, ours["peak_ratio"]


if __name__ == "__main__":
    sys.exit(print(pack_ssp(Path(sys.argv[1]))))

