"""The estimator FMU built with the calibrated parameters baked in (`./build-fmu`), co-simulated
with fmpy against the plant FMU, reproduces the offline RMSE table of `emb-calibrate all`
(target/fmu/report/report.json) to 1e-9 relative."""

import json

import pytest
from fmpy import read_model_description

from harness import cosim

REPORT = cosim.FMU_DIR / "report" / "report.json"
RELATIVE = 1e-9

# report.json field of each co-simulated estimate.
FIELDS = {"clamp_force_stiffness": "stiffness", "clamp_force_torque": "torque_balance", "clamp_force_estimate": "tuned"}

# FMU parameter name -> path in the parameter file.
PARAMETERS = {
    "stiffness_a3": ("stiffness", "a3"),
    "stiffness_a2": ("stiffness", "a2"),
    "stiffness_a1": ("stiffness", "a1"),
    "stiffness_a0": ("stiffness", "a0"),
    "contact_angle": ("stiffness", "contact_angle"),
    "friction_torque": ("torque_balance", "friction_torque"),
    "friction_load_coefficient": ("torque_balance", "friction_load_coefficient"),
    "process_noise": ("process_noise",),
    "measurement_noise": ("measurement_noise",),
    "initial_covariance": ("initial_covariance",),
}


@pytest.fixture(scope="session")
def calibration() -> dict:
    if not REPORT.exists():
        pytest.fail(f"{REPORT} is missing: run ./build-fmu", pytrace=False)
    return json.loads(REPORT.read_text())


def row(calibration: dict, profile: str) -> dict:
    return next(r for r in calibration["rows"] if r["recording"] == f"bench:{profile}")


def assert_close(measured: float, expected: float, what: str) -> None:
    assert abs(measured - expected) <= RELATIVE * abs(expected), f"{what}: FMU {measured!r}, report {expected!r}"


def test_the_fmu_starts_with_the_calibrated_parameters(estimator_fmu, calibration):
    """The start values in modelDescription.xml are the tuned parameters, bit for bit (the
    precondition of the comparisons below: otherwise ./build-fmu has not baked this report)."""
    start = {v.name: float(v.start) for v in read_model_description(str(estimator_fmu)).modelVariables if v.start is not None}
    for name, path in PARAMETERS.items():
        value = calibration["tuned"]
        for key in path:
            value = value[key]
        assert start[name] == value, f"{name}: FMU start {start[name]!r}, report {value!r}: run ./build-fmu"


def test_stepwise_cosimulation_reproduces_the_offline_table(stepwise, calibration, report):
    """The session's stepwise co-simulation (the FMU with its start values, i.e. the baked
    parameters) gives the models' and the tuned filter's RMSE of the report."""
    measured = cosim.rmse(stepwise)
    expected = row(calibration, "stepwise")
    for column, field in FIELDS.items():
        assert_close(measured[column], expected[field], f"stepwise {field}")
    report("stepwise RMSE, FMU co-simulation [N]", "\n".join(f"{f:<16}{measured[c]:.6f}" for c, f in FIELDS.items()))


def test_untuned_filter_reproduces_the_offline_table(estimator_fmu, plant_fmu, virtual_bench, calibration):
    """The same FMU with the method's untuned filter set (Q = R = P0 = 1)."""
    untuned = cosim.run_profile("stepwise", estimator_parameters={"process_noise": 1.0, "measurement_noise": 1.0, "initial_covariance": 1.0})
    assert_close(cosim.rmse(untuned)["clamp_force_estimate"], row(calibration, "stepwise")["untuned"], "stepwise untuned")


@pytest.mark.parametrize("profile", ["abs", "panic", "random"])
def test_held_out_profiles_reproduce_the_offline_table(profile, estimator_fmu, plant_fmu, virtual_bench, calibration):
    measured = cosim.rmse(cosim.run_profile(profile))
    expected = row(calibration, profile)
    for column, field in FIELDS.items():
        assert_close(measured[column], expected[field], f"{profile} {field}")
