"""The estimator FMU at any communication step, the nominal calibration unchanged.

Co-simulation: the plant and the estimator through fmpy, both stepped at the same h (or
alternating steps). The fused RMSE against the exact force at 0.5 and 1 ms is at most 1.1 x the
0.2 ms figure, at 2 ms at most 1.25 x, alternating 0.2/1 ms and 0.1 ms at most 1.1 x, and
below the stiffness model alone; at 0.2 ms the figures are those of the recording harness
(harness/cosim.py). The profiles with a fast-modulated demand (abs, random) miss the bound at
1 and 2 ms (strict xfail, figures in the report; abs also misses "below the stiffness model" at
every step, since the blend tuned on stepwise already does at 0.2 ms): the demand held over the step makes the
current controller's transient repeat at the step rate, and the estimator, sampling in step
with it, never sees its mean (docs/estimator.md); its own discretisation is not the cause, since
the estimator alone on the 0.2 ms recording decimated to 1 and 2 ms holds the bound on every
profile (the last test; abs but for "below the stiffness model"). The step tables of docs/estimator.md and the README are generated from the native
co-simulation of `emb-calibrate steps` (target/fmu/report/steps.json); these fmpy runs check
that it gives their figures and uses their bounds."""

import numpy as np
import pytest

from harness import cosim, readme_tables
from harness.cosim import ESTIMATOR_REAL_OUTPUTS, H, PLANT_OUTPUTS, Slave

PROFILES = ("stepwise", "ramp", "abs", "panic", "random")

STEPS = {
    "0.2 ms": lambda k: 2e-4,
    "0.5 ms": lambda k: 5e-4,
    "1 ms": lambda k: 1e-3,
    "2 ms": lambda k: 2e-3,
    "0.2/1 ms": lambda k: 2e-4 if k % 2 == 0 else 1e-3,
    "0.1 ms": lambda k: 1e-4,
}

LIMITS = {"0.5 ms": 1.1, "1 ms": 1.1, "2 ms": 1.25, "0.2/1 ms": 1.1, "0.1 ms": 1.1}
"""Largest fused RMSE as a multiple of the 0.2 ms figure."""

SHORT: dict = {}
"""Cases run on a subset of the profiles only (none at present)."""

MISSED = {("abs", case) for case in LIMITS} | {("random", "1 ms"), ("random", "2 ms")}
"""(profile, case) known to miss the bound in co-simulation (module docstring). On abs the
fixed blend tuned on stepwise is above the stiffness model alone at every step, 0.2 ms included
(README results)."""


def cosimulate(demand: np.ndarray, steps) -> dict:
    """Plant and estimator stepped by `steps(k)` from t = 0 to the profile's end, in the order
    of harness.cosim.cosimulate; a constant step uses the exact clock t = k*h, variable steps
    the accumulated one. The demand is the profile's sample at or before t. Returns the
    per-step arrays of h, the exact force and the three estimates."""
    end = len(demand) * H
    constant = steps(0) == steps(1)
    plant, estimator = Slave(cosim.PLANT_FMU, "plant"), Slave(cosim.ESTIMATOR_FMU, "estimator")
    try:
        p_demand, p_out = plant.reals(["force_demand"]), plant.reals(PLANT_OUTPUTS)
        e_in, e_out = estimator.reals(["motor_angle", "motor_current_q"]), estimator.reals(ESTIMATOR_REAL_OUTPUTS)
        rows = []
        t, k = 0.0, 0
        while t < end - 1e-9:
            h = steps(k)
            p_demand.set(demand[min(int(t / H + 1e-6), len(demand) - 1)])
            outputs = p_out.get()
            e_in.set(outputs[0], outputs[1])
            assert estimator.do_step(t, h) == 0
            estimates = e_out.get()
            rows.append((h, outputs[3], estimates[0], estimates[1], estimates[2]))
            plant.do_step(t, h)
            k += 1
            t = k * h if constant else t + h
    finally:
        estimator.close()
        plant.close()
    r = np.array(rows)
    return {"h": r[:, 0], "exact": r[:, 1], "fused": r[:, 2], "stiffness": r[:, 3], "torque": r[:, 4]}


def rmse(run: dict, name: str) -> float:
    """RMSE over time: each step weighted by its length."""
    w = run["h"]
    return float(np.sqrt(np.sum(w * (run[name] - run["exact"]) ** 2) / np.sum(w)))


@pytest.fixture(scope="module")
def figures(estimator_fmu, plant_fmu, virtual_bench) -> dict:
    """{(profile, case): {"fused", "stiffness", "torque"}} for every profile and step case."""
    out = {}
    for profile in PROFILES:
        demand = cosim.profile(profile)
        for case, steps in STEPS.items():
            if profile in SHORT.get(case, PROFILES):
                run = cosimulate(demand, steps)
                out[profile, case] = {name: rmse(run, name) for name in ("fused", "stiffness", "torque")}
    return out


def test_figures_at_0_2_ms_are_the_recording_harness_ones(figures, stepwise):
    assert figures["stepwise", "0.2 ms"]["fused"] == pytest.approx(
        cosim.rmse(stepwise)["clamp_force_estimate"], rel=1e-12
    )


def test_the_generated_step_figures_are_the_fmpy_ones(figures):
    """steps.json of `emb-calibrate steps` (./build-fmu): the same profiles, cases and bounds,
    and every RMSE that of the FMUs stepped through fmpy (to rounding: the sums differ in
    order)."""
    rep = readme_tables.steps_report()
    assert rep["cases"] == list(STEPS)
    assert [row["profile"] for row in rep["rows"]] == list(PROFILES)
    assert dict(zip(rep["cases"], rep["bounds"])) == {case: LIMITS.get(case) for case in STEPS}
    for row in rep["rows"]:
        for case, cell in zip(rep["cases"], row["cells"]):
            for name in ("fused", "stiffness", "torque"):
                assert cell[name] == pytest.approx(figures[row["profile"], case][name], rel=1e-9), (row["profile"], case, name)


CASES = [
    pytest.param(profile, case, marks=[pytest.mark.xfail(strict=True, reason="abs: fused above the stiffness model at every step; random: plant response within a held step")] if (profile, case) in MISSED else [])
    for case in STEPS
    if case != "0.2 ms"
    for profile in SHORT.get(case, PROFILES)
]


def test_report(figures, report):
    lines = [f"{'profile':<10}" + "".join(f"{case:>10}" for case in STEPS) + f"{'stiffness':>11}"]
    for profile in PROFILES:
        row = [figures.get((profile, case), {}).get("fused") for case in STEPS]
        lines.append(
            f"{profile:<10}"
            + "".join(f"{'-':>10}" if x is None else f"{x:>10.1f}" for x in row)
            + f"{figures[profile, '0.2 ms']['stiffness']:>11.1f}"
        )
    report("Fused RMSE [N] by communication step (plant and estimator at the same h)", "\n".join(lines))


@pytest.mark.parametrize("profile,case", CASES)
def test_fused_rmse_holds_at_other_communication_steps(figures, profile, case):
    base, here = figures[profile, "0.2 ms"]["fused"], figures[profile, case]
    assert here["fused"] <= LIMITS[case] * base, (base, here)
    assert here["fused"] < here["stiffness"], here


ALONE = {"1 ms": 5, "2 ms": 10}
"""The estimator alone at these steps: every fifth or tenth sample of the 0.2 ms run."""


@pytest.fixture(scope="module")
def alone(estimator_fmu, stepwise) -> dict:
    """{profile: (the fused RMSE of the 0.2 ms run, {case: (fused, stiffness) RMSE})}: the
    0.2 ms co-simulation's inputs every 1 or 2 ms, fed to the estimator FMU stepped at that
    period, judged at those instants."""
    out = {}
    for profile in PROFILES:
        recording = stepwise if profile == "stepwise" else cosim.run_profile(profile)
        exact = recording["clamp_force"]
        full = np.sqrt(np.mean((recording["clamp_force_estimate"] - exact) ** 2))
        cases = {}
        for case, decimation in ALONE.items():
            sub = slice(None, None, decimation)
            run = cosim.run_estimator(
                estimator_fmu, recording["motor_angle"][sub], recording["motor_current_q"][sub], decimation * H
            )
            cases[case] = tuple(np.sqrt(np.mean((run[name] - exact[sub]) ** 2)) for name in ("clamp_force", "clamp_force_stiffness"))
        out[profile] = (full, cases)
    return out


@pytest.mark.parametrize("profile", PROFILES)
def test_the_estimator_alone_at_a_longer_step_holds_the_bound(alone, profile):
    """Within the case's bound of the 0.2 ms run on every profile, and equal to the "alone"
    figures of steps.json."""
    full, cases = alone[profile]
    rep = readme_tables.steps_report()
    assert rep["alone"] == list(ALONE)
    generated = {row["profile"]: row["alone"] for row in rep["rows"]}[profile]
    for (case, (fused, stiffness)), cell in zip(cases.items(), generated):
        assert (cell["fused"], cell["stiffness"]) == pytest.approx((fused, stiffness), rel=1e-9), case
        assert fused <= LIMITS[case] * full, (case, full, fused)


@pytest.mark.parametrize(
    "profile",
    [
        pytest.param(p, marks=pytest.mark.xfail(strict=True, reason="abs: fused above the stiffness model at 0.2 ms already"))
        if p == "abs"
        else p
        for p in PROFILES
    ],
)
def test_the_estimator_alone_at_a_longer_step_beats_the_stiffness_model(alone, profile):
    for case, (fused, stiffness) in alone[profile][1].items():
        assert fused < stiffness, (case, fused, stiffness)
