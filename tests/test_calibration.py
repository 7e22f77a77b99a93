"""The estimator FMU built with the calibrated parameters baked in (`./build-fmu`), co-simulated
with fmpy against the plant FMU, reproduces the offline RMSE table of `emb-calibrate all`
(target/fmu/report/report.json) to 1e-9 relative; the plant-variant tables of docs/calibration.md
are what `emb-calibrate all --set-plant ...` gives (the default rows and two variants regenerated)."""

import json
import subprocess
import zipfile

import pytest
from fmpy import read_model_description

from harness import cosim

REPORT = cosim.FMU_DIR / "report" / "report.json"
RELATIVE = 1e-9

# report.json field of each co-simulated estimate.
FIELDS = {"clamp_force_stiffness": "stiffness", "clamp_force_torque": "torque_balance", "clamp_force_estimate": "tuned"}


@pytest.fixture(scope="session")
def calibration() -> dict:
    if not REPORT.exists():
        pytest.fail(f"{REPORT} is missing: run ./build-fmu", pytrace=False)
    return json.loads(REPORT.read_text())


def row(calibration: dict, profile: str) -> dict:
    return next(r for r in calibration["rows"] if r["recording"] == f"bench:{profile}")


def assert_close(measured: float, expected: float, what: str) -> None:
    assert abs(measured - expected) <= RELATIVE * abs(expected), f"{what}: FMU {measured!r}, report {expected!r}"


def test_the_fmu_starts_with_the_calibrated_parameters(estimator_fmu):
    """The start values in modelDescription.xml are the parameter file of the calibration
    (target/fmu/report/params.json: the FMU's parameter names to numbers), bit for bit, every
    parameter (the precondition of the comparisons below: otherwise ./build-fmu has not
    packaged this report's parameters)."""
    if not cosim.PARAMS.exists():
        pytest.fail(f"{cosim.PARAMS} is missing: run ./build-fmu", pytrace=False)
    params = json.loads(cosim.PARAMS.read_text())
    variables = read_model_description(str(estimator_fmu)).modelVariables
    kinds = {"Real": float, "Integer": int}
    start = {v.name: kinds[v.type](v.start) for v in variables if v.causality == "parameter" and v.type in kinds}
    assert list(params) == list(start), "params.json holds every Real and Integer parameter, in value-reference order"
    assert all(type(params[n]) is type(start[n]) for n in params), "Integers as JSON integers"
    for name, value in params.items():
        assert start[name] == value, f"{name}: FMU start {start[name]!r}, params.json {value!r}: run ./build-fmu"
    with zipfile.ZipFile(estimator_fmu) as z:
        assert json.loads(z.read("resources/parameters.json")) == params, "resources/parameters.json is params.json"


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


# ------------------------------------------------------------------------------ plant variants

DOC = cosim.ROOT / "docs" / "calibration.md"
VARIANTS_HEADER = (
    "plant (`--set-plant`)",
    "standstill / bandwidth [rad/s]",
    "Q/R",
    "recording",
    "stiffness model [N]",
    "torque balance model [N]",
    "untuned filter [N]",
    "GA-tuned filter [N]",
    "vs untuned",
    "vs better model",
)
OTHER_HEADER = (
    "plant (`--set-plant`)",
    "standstill / bandwidth [rad/s]",
    "stepwise: stiffness / torque balance / GA-tuned [N]",
    "vs better model: stepwise",
    "abs",
    "panic",
    "random",
)
# Regenerated here (one `emb-calibrate all` of ~8 s each); the default rows come from the
# build's own report.json.
REGENERATED = {"variants": [("friction_scale=0.5",)], "variants-other": [("current_noise_std=0",)]}


def doc_table(marker: str, header: tuple) -> dict:
    """The table between `<!-- {marker} -->` and `<!-- end {marker} -->` in docs/calibration.md:
    {settings tuple: [row cells, ...]} (a row with an empty first cell continues the one above)."""
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing (it holds the plant-variant tables)", pytrace=False)
    text = DOC.read_text()
    start, end = f"<!-- {marker} -->", f"<!-- end {marker} -->"
    assert start in text and end in text, f"{DOC.name} has no table marked {start} ... {end}"
    lines = [line.strip() for line in text.split(start, 1)[1].split(end, 1)[0].splitlines() if line.strip().startswith("|")]
    cells = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    assert tuple(cells[0]) == header, cells[0]
    table, key = {}, None
    for row in cells[2:]:
        assert len(row) == len(header), row
        if row[0]:
            key = () if row[0] == "default" else tuple(s.strip().strip("`") for s in row[0].split(","))
            table[key] = []
        table[key].append(row)
    return table


def assert_shown(cell: str, value: float, what: str) -> None:
    """`cell` ("125.5", "+9.22 %", "0.0806") is `value` rounded to the digits shown."""
    text = cell.replace("%", "").replace("+", "").strip()
    decimals = len(text.split(".")[1]) if "." in text else 0
    assert abs(float(text) - value) <= 0.5 * 10.0**-decimals + 1e-9, f"{what}: doc {cell}, regenerated {value:.6g}"


def variant_report(emb_calibrate, settings: tuple, tmp_path) -> dict:
    if not settings:
        return json.loads(REPORT.read_text())
    out = tmp_path / "_".join(settings)
    args = [emb_calibrate, "all", "--out-dir", out]
    for item in settings:
        args += ["--set-plant", item]
    run = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads((out / "report.json").read_text())
    assert report["plant"] == list(settings)
    return report


def standstill_bandwidth(report: dict) -> str:
    tuned = report["tuned"]
    return f"{tuned['torque_balance']['standstill_speed']:.0f} / {tuned['differentiator_bandwidth']:.0f}"


@pytest.mark.parametrize("settings", [(), *REGENERATED["variants"]], ids=lambda s: ",".join(s) or "default")
def test_plant_variant_rows_of_the_doc_are_what_emb_calibrate_gives(settings, emb_calibrate, calibration, tmp_path):
    """The doc's plant-variant table (docs/calibration.md, `<!-- variants -->`): the rows of a
    variant equal a fresh `emb-calibrate all --set-plant ...` to the digits shown."""
    rows = doc_table("variants", VARIANTS_HEADER)
    assert settings in rows, f"no row for {settings or 'default'}"
    report = variant_report(emb_calibrate, settings, tmp_path)
    by_recording = {r["recording"]: r for r in report["rows"]}
    doc = rows[settings]
    assert doc[0][1] == standstill_bandwidth(report), doc[0][1]
    assert_shown(doc[0][2], report["tuning"]["ratio"], "Q/R")
    assert [r[3] for r in doc] == ["stepwise", "abs (held out)", "panic (held out)", "random (held out)"]
    for cells in doc:
        name = cells[3].split()[0]
        r = by_recording[f"bench:{name}"]
        assert r["held_out"] == ("held out" in cells[3])
        for cell, field in zip(cells[4:], ("stiffness", "torque_balance", "untuned", "tuned", "improvement_vs_untuned", "improvement_vs_best_model")):
            assert_shown(cell, r[field], f"{settings} {name} {field}")


@pytest.mark.parametrize("settings", REGENERATED["variants-other"], ids=lambda s: ",".join(s))
def test_other_knob_rows_of_the_doc_are_what_emb_calibrate_gives(settings, emb_calibrate, tmp_path):
    """The doc's second variant table (`<!-- variants-other -->`), one regenerated row."""
    rows = doc_table("variants-other", OTHER_HEADER)
    assert settings in rows and len(rows[settings]) == 1, f"no row for {settings}"
    (cells,) = rows[settings]
    report = variant_report(emb_calibrate, settings, tmp_path)
    r = {row["recording"].removeprefix("bench:"): row for row in report["rows"]}
    assert cells[1] == standstill_bandwidth(report), cells[1]
    for cell, field in zip(cells[2].split("/"), ("stiffness", "torque_balance", "tuned")):
        assert_shown(cell, r["stepwise"][field], f"{settings} stepwise {field}")
    for cell, name in zip(cells[3:], ("stepwise", "abs", "panic", "random")):
        assert_shown(cell, r[name]["improvement_vs_best_model"], f"{settings} {name} vs better model")
