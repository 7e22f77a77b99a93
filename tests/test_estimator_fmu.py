"""The estimator FMU through fmpy: bit-exact against the Rust library's offline results
(`virtual-bench estimate`), bad input, and the packaging of both FMUs (validators, exported
symbols, archive entries, reproducible archives)."""

import math
import subprocess
import zipfile

import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from harness import cosim

H = cosim.H
OUTPUT_NAMES = cosim.ESTIMATOR_REAL_OUTPUTS  # the 6 Real outputs, as named in the FMU
ENCODER_COUNT = 2 * math.pi / 1000  # 1,000 counts per motor turn [rad]
ADC_LSB = 80.0 / 4096  # 12-bit current ADC over +-40 A [A]

# Samples the estimator must reject: index -> (motor_angle, motor_current_q, estimator_status).
BAD_SAMPLES = {
    3000: (math.nan, 5.0, 1),
    3001: (25.0, math.inf, 1),
    6000: (-math.inf, 2.0, 1),
    9000: (20.0, 500.0, 2),  # beyond current_limit (200 A)
    9001: (2.0e4, 1.0, 2),  # beyond angle_limit (1e4 rad)
}

# The 34 functions of the FMI 2.0 Co-Simulation API (fmi2Functions.h: 25 common + 9 CS).
FMI2_CS_FUNCTIONS = {
    "fmi2" + name
    for name in (
        "GetTypesPlatform GetVersion SetDebugLogging Instantiate FreeInstance SetupExperiment "
        "EnterInitializationMode ExitInitializationMode Terminate Reset "
        "GetReal GetInteger GetBoolean GetString SetReal SetInteger SetBoolean SetString "
        "GetFMUstate SetFMUstate FreeFMUstate SerializedFMUstateSize SerializeFMUstate DeSerializeFMUstate "
        "GetDirectionalDerivative "
        "SetRealInputDerivatives GetRealOutputDerivatives DoStep CancelStep "
        "GetStatus GetRealStatus GetIntegerStatus GetBooleanStatus GetStringStatus"
    ).split()
}


def synthetic_input(n: int = 12_500, seed: int = 7, bad_samples: bool = True):
    """2.5 s of encoder angle and q-current: apply/release ramps from rest past the contact
    angle (~15.9 rad) up to 30 rad, the angle floored to whole encoder counts, the current a
    rough torque balance with a friction step, Gaussian noise and 12-bit quantisation; plus
    the BAD_SAMPLES unless told not to."""
    t = np.arange(n) * H
    angle = np.interp(t, [0, 0.1, 0.7, 1.0, 1.4, 1.7, 2.2, 2.5], [0, 0, 30, 30, 18, 26, 0, 0])
    angle = np.floor(angle / ENCODER_COUNT) * ENCODER_COUNT
    delta = np.maximum(1.889e-5 * angle - 0.3e-3, 0.0)
    force = 8e6 * delta + 1.7e14 * delta**3
    speed = np.gradient(angle, H)
    current = (1.889e-5 * force + 0.0104 * np.tanh(speed)) / 21.7e-3
    current += np.random.default_rng(seed).normal(0.0, 0.05, n) + 0.02
    current = np.round(current / ADC_LSB) * ADC_LSB
    for k, (a, i, _) in BAD_SAMPLES.items() if bad_samples else ():
        angle[k], current[k] = a, i
    return t, angle, current


def run_estimator_fmu(fmu, angle, current, logger=None, steps=None):
    """One fmi2DoStep per sample on the estimator alone, of h or of `steps[k]`: (doStep
    statuses, Real outputs [n x 6], estimator_status)."""
    n = len(angle)
    times = np.arange(n) * H if steps is None else np.concatenate([[0.0], np.cumsum(steps[:-1])])
    steps = np.full(n, H) if steps is None else steps
    with cosim.Slave(fmu, "estimator", logger=logger) as estimator:
        inputs = estimator.reals(["motor_angle", "motor_current_q"])
        outputs = estimator.reals(OUTPUT_NAMES)
        statuses, reals, codes = np.empty(n, int), np.empty((n, len(OUTPUT_NAMES))), np.empty(n, int)
        for k in range(n):
            inputs.set(angle[k], current[k])
            statuses[k] = estimator.do_step(times[k], steps[k])
            reals[k] = outputs.get()
            codes[k] = estimator.get_integer("estimator_status")
    return statuses, reals, codes


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


def test_outputs_equal_the_rust_library_bit_for_bit(estimator_fmu, virtual_bench, tmp_path):
    t, angle, current = synthetic_input()
    csv = tmp_path / "input.csv"
    with open(csv, "w") as f:
        f.write("time,motor_angle,motor_current_q\n")
        f.writelines(f"{float(a)!r},{float(b)!r},{float(c)!r}\n" for a, b, c in zip(t, angle, current))
    # The FMU's parameters are the calibrated file's; the offline run is told the same file.
    run = subprocess.run([virtual_bench, "estimate", csv, "--params", cosim.PARAMS], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    header, *rows = run.stdout.splitlines()
    assert header.split(",") == ["time", *OUTPUT_NAMES, "estimator_status"]
    offline = np.array([[float(x) for x in row.split(",")] for row in rows])
    assert offline.shape == (len(t), 8)

    statuses, reals, codes = run_estimator_fmu(estimator_fmu, angle, current)

    assert np.array_equal(bits(offline[:, 0]), bits(t))
    for i, name in enumerate(OUTPUT_NAMES):
        mismatch = np.flatnonzero(bits(reals[:, i]) != bits(offline[:, 1 + i]))
        assert mismatch.size == 0, f"{name}: first mismatch at sample {mismatch[:1]}"
    assert np.array_equal(codes, offline[:, 7].astype(int))
    # The series exercises what it should: contact (the stiffness model produces force), the
    # three statuses, and fmi2Warning exactly on the rejected samples.
    assert reals[:, 1].max() > 5_000.0
    assert {k: codes[k] for k in BAD_SAMPLES} == {k: s for k, (_, _, s) in BAD_SAMPLES.items()}
    assert np.flatnonzero(codes != 0).tolist() == sorted(BAD_SAMPLES)
    assert np.flatnonzero(statuses != 0).tolist() == sorted(BAD_SAMPLES)
    assert set(statuses[list(BAD_SAMPLES)]) == {1}  # fmi2Warning


def test_nan_input_warns_holds_the_estimate_and_good_samples_continue(estimator_fmu):
    _, angle, current = synthetic_input(n=2_000, bad_samples=False)
    k_bad = 1_000
    log = []
    dirty_angle = np.insert(angle, k_bad, math.nan)
    dirty_current = np.insert(current, k_bad, current[k_bad])
    statuses, reals, codes = run_estimator_fmu(
        estimator_fmu, dirty_angle, dirty_current, logger=lambda *entry: log.append(entry)
    )
    # The run without it, its sample after the bad one's place one long step later.
    steps = np.full(len(angle), H)
    steps[k_bad - 1] = 2 * H
    _, clean, _ = run_estimator_fmu(estimator_fmu, angle, current, steps=steps)

    assert statuses[k_bad] == 1  # fmi2Warning (fmpy raises on fmi2Error only)
    assert codes[k_bad] == 1  # estimator_status: NaN/Inf input, sample skipped
    assert np.array_equal(bits(reals[k_bad]), bits(reals[k_bad - 1]))  # outputs held
    warnings = [m for s, _, m in log if s == 1]
    assert len(warnings) == 1 and "estimator_status 1 (NonFinite)" in warnings[0] and "motor_angle = NaN" in warnings[0], log
    # Before and after the bad sample: the run without it, bit for bit (the sample after it
    # discretised for the interval since the last good one); statuses back to OK.
    assert np.array_equal(bits(reals[:k_bad]), bits(clean[:k_bad]))
    assert np.array_equal(bits(reals[k_bad + 1 :]), bits(clean[k_bad:]))
    assert set(statuses[k_bad + 1 :]) == {0} and set(codes[k_bad + 1 :]) == {0}


def test_simulate_fmu_with_the_inputs_unconnected_is_quiet(estimator_fmu):
    """fmpy's simulate_fmu on the estimator alone, every input 0 (a de-energised, released
    brake): no fault (the still-current rule once flagged the exact 0 after 16 ms), no
    warning, no force."""
    log = []
    r = simulate_fmu(
        str(estimator_fmu),
        stop_time=1.0,
        output=["fault_status", "estimator_status", "clamp_force"],
        debug_logging=True,
        logger=lambda *entry: log.append(entry),
    )
    assert len(r) > 500
    assert set(r["fault_status"]) == {0} and set(r["estimator_status"]) == {0}
    assert set(r["clamp_force"]) == {0.0}
    # (environment, instance, status, category, message): every line fmi2OK.
    assert log and all(entry[2] == 0 for entry in log), log


def test_fmpy_validation_finds_no_problems(estimator_fmu, plant_fmu):
    for fmu in (estimator_fmu, plant_fmu):
        assert validate_fmu(str(fmu)) == [], fmu.name


def test_fmu_manipulation_toolbox_reports_compliance(estimator_fmu, plant_fmu, venv_bin, tmp_path):
    for fmu in (estimator_fmu, plant_fmu):
        run = subprocess.run(
            [venv_bin / "fmutool", "-input", fmu, "-check"], cwd=tmp_path, capture_output=True, text=True
        )
        output = run.stdout + run.stderr
        assert run.returncode == 0, output
        assert "This FMU seems to be compliant with FMI-2.0." in output, output
        assert "No semantic error against the FMI-2 standard." in output, output
        assert "ERROR" not in output, output


def test_packaged_xml_agrees_with_the_code(estimator_fmu, plant_fmu, fmu_pack):
    for model, fmu in (("estimator", estimator_fmu), ("plant", plant_fmu)):
        run = subprocess.run([fmu_pack, "check", "--model", model, fmu], capture_output=True, text=True)
        assert run.returncode == 0, run.stderr


def test_archives_hold_exactly_their_entries_and_export_all_fmi2_functions(estimator_fmu, plant_fmu, tmp_path):
    for identifier, fmu in (("EmbForceEstimator", estimator_fmu), ("EmbPlant", plant_fmu)):
        library = f"binaries/linux64/{identifier}.so"
        dll = f"binaries/win64/{identifier}.dll"
        resources = ["resources/parameters.json"] if identifier == "EmbForceEstimator" else []
        with zipfile.ZipFile(fmu) as z:
            assert sorted(z.namelist()) == sorted(["modelDescription.xml", library, dll, *resources, "documentation/index.html"])
            so = z.extract(library, tmp_path / identifier)
        nm = subprocess.run(["nm", "-D", "--defined-only", so], check=True, capture_output=True, text=True).stdout
        exported = {fields[-1] for fields in map(str.split, nm.splitlines()) if fields and fields[-1].startswith("fmi2")}
        assert exported == FMI2_CS_FUNCTIONS, (identifier, exported ^ FMI2_CS_FUNCTIONS)
        assert len(exported) == 34


def test_packaging_twice_gives_byte_identical_archives(fmu_pack, tmp_path):
    for model, crate in (("estimator", "EmbForceEstimator"), ("plant", "EmbPlant")):
        library = cosim.require(cosim.RELEASE_DIR / f"lib{crate}.so")  # cargo's name of the cdylib
        params = ["--params", cosim.PARAMS] if model == "estimator" else []
        archives = []
        for run in ("a", "b"):
            out = tmp_path / run / f"{model}.fmu"
            run = subprocess.run(
                [fmu_pack, "pack", "--model", model, *params, "--library", f"linux64={library}", "--out", out],
                capture_output=True,
                text=True,
            )
            assert run.returncode == 0, f"{run.stderr} (run ./build-fmu)"
            archives.append(out.read_bytes())
        assert archives[0] == archives[1], model
