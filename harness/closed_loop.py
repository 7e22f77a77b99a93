"""The brake's force loop closed on the estimate (sensorless) beside the loop closed on the
plant's force sensor: the plant FMU with `feedback_source = 1` and its `force_feedback` input
set, every step, from the estimator FMU's fused `clamp_force` (harness/cosim.py order: the
estimate computed from the plant's outputs at t_k closes the loop over [t_k, t_k+1]).

Tracking is judged on the plant's exact force F against the demand d:
- `rmse`: RMS of F - d over the whole profile;
- `peak_ratio`: max F over max d;
- per hold (the demand constant at a level > 0 for at least HOLD_MIN seconds, entered by a step
  |Δ| = |d - d_before|):
  - `overshoot`: the largest excursion past the hold's final force (the mean over its last
    tenth) in the step's direction, over |Δ|;
  - `settling`: time from the step until F stays within max(SETTLE_FRACTION * |Δ|,
    SETTLE_FLOOR) of that final force to the end of the hold (overshoot and settling measure
    the loop's dynamics, apart from its accuracy);
  - `hold_error`: mean |F - d| over the second half of the hold (the accuracy: on the
    estimate, the estimator's bias);
  - `hold_drift`: peak-to-peak F over the second half of the hold (the caliper relaxing under
    a held angle, or a loop hunting);
  - `hold_reversals`: motor direction reversals (|speed| > REVERSAL_SPEED) over the second half
    of the hold: a limit cycle reverses, a relaxing hold does not move.
  Each is reported as its worst (largest) value over the holds;
- `fault_alarms`: samples with the estimator's fault_status set (NaN if not recorded).

Sensor faults on the loop closed on the estimate (`measure_faults`, docs/faults.md): each
current and encoder fault of the plant's fault injection (FAULTS), FAULT_DURATION long from
FAULT_ONSET in the stepwise profile's apply from 1.25 to 7 kN (its first FAULT_PROFILE_END
seconds), judged by `fault_tracking`: the peak exact force over the largest demand, and mean
|F - d| over the rest of the 7 kN hold from FAULT_SETTLE after the fault.

    python -m harness.closed_loop [PROFILE ...]    # prints the table of both loops
    python -m harness.closed_loop --faults         # prints the sensor-fault table
"""

import argparse
import functools
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from harness import cosim

PROFILES = ("stepwise", "abs", "panic", "random")
HOLD_MIN = 0.2
"""Shortest constant-demand stretch counted as a hold [s]."""
SETTLE_FRACTION = 0.05
SETTLE_FLOOR = 50.0
"""Settling band: 5 % of the step, at least 50 N [N]."""
REVERSAL_SPEED = 0.5
"""Motor speed below which the rotor counts as at rest [rad/s] (the plant sticks at 0)."""
ESTIMATE = cosim.COLUMNS.index("clamp_force_estimate")


def run(profile: str, sensorless: bool, plant_parameters=None, estimator_parameters=None, delayed=False) -> dict:
    """One co-simulation of `profile` with the force loop on the force sensor or on the estimate;
    `delayed`: the plant gets the estimate of the step before (0 at the first step), the one
    step more of loop delay of a Jacobi master."""
    demand = cosim.profile(profile)
    if not sensorless:
        return cosim.cosimulate(demand, plant_parameters, estimator_parameters)
    parameters = {**(plant_parameters or {}), "feedback_source": 1}
    previous = [0.0]

    def feedback(_k, row):
        if not delayed:
            return row[ESTIMATE]
        previous.append(row[ESTIMATE])
        return previous.pop(0)

    return cosim.cosimulate(demand, parameters, estimator_parameters, force_feedback=feedback)


def holds(demand: np.ndarray) -> list:
    """(start, end, level, step) of every hold: constant demand > 0 for at least HOLD_MIN."""
    edges = np.flatnonzero(np.diff(demand)) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [len(demand)]])
    out = []
    for s, e in zip(starts, ends):
        if demand[s] > 0 and (e - s) * cosim.H >= HOLD_MIN and s > 0:
            out.append((s, e, demand[s], demand[s] - demand[s - 1]))
    return out


def tracking(recording: dict) -> dict:
    """The metrics of the module docstring for one recording (exact force vs demand)."""
    demand, force = recording["force_demand"], recording["clamp_force"]
    error = force - demand
    result = {
        "rmse": float(np.sqrt(np.mean(error**2))),
        "peak_ratio": float(force.max() / demand.max()),
        "overshoot": float("nan"),
        "settling": float("nan"),
        "hold_error": float("nan"),
        "hold_drift": float("nan"),
        "hold_reversals": float("nan"),
        "fault_alarms": float("nan") if "fault_status" not in recording else int(np.count_nonzero(recording["fault_status"])),
    }
    segments = holds(demand)
    if not segments:
        return result
    speed = recording["motor_speed"]
    overshoot, settling, hold_error, drift, reversals = [], [], [], [], []
    for s, e, level, step in segments:
        f = force[s:e]
        final = np.mean(f[-max(1, len(f) // 10) :])
        overshoot.append(max(0.0, float(np.max((f - final) * np.sign(step)))) / abs(step))
        outside = np.flatnonzero(np.abs(f - final) > max(SETTLE_FRACTION * abs(step), SETTLE_FLOOR))
        settling.append(0.0 if outside.size == 0 else (outside[-1] + 1) * cosim.H)
        half = slice(len(f) // 2, len(f))
        hold_error.append(float(np.mean(np.abs(f[half] - level))))
        drift.append(float(np.ptp(f[half])))
        w = speed[s:e][half]
        direction = np.sign(w[np.abs(w) > REVERSAL_SPEED])
        reversals.append(int(np.count_nonzero(np.diff(direction))))
    result.update(
        overshoot=max(overshoot),
        settling=max(settling),
        hold_error=max(hold_error),
        hold_drift=max(drift),
        hold_reversals=max(reversals),
    )
    return result


COLUMNS = (
    ("tracking RMSE [N]", "rmse", 1, "{:.1f}"),
    ("peak / max demand", "peak_ratio", 1, "{:.3f}"),
    ("overshoot [%]", "overshoot", 100, "{:.1f}"),
    ("settling [ms]", "settling", 1e3, "{:.0f}"),
    ("hold error [N]", "hold_error", 1, "{:.1f}"),
    ("hold drift [N]", "hold_drift", 1, "{:.1f}"),
    ("hold reversals", "hold_reversals", 1, "{:.0f}"),
)
"""(heading, metric, scale, format) of the table columns."""


def _cell(m: dict, metric: str, scale: float, fmt: str) -> str:
    value = m[metric]
    return "-" if np.isnan(value) else fmt.format(scale * value)


def table(rows: dict) -> str:
    """Markdown table of {(profile, loop): metrics}, one row each."""
    lines = [
        "| profile | force loop on | " + " | ".join(c[0] for c in COLUMNS) + " |",
        "| --- | --- |" + " ---: |" * len(COLUMNS),
    ]
    for (profile, loop), m in rows.items():
        lines.append(f"| {profile} | {loop} | " + " | ".join(_cell(m, *c[1:]) for c in COLUMNS) + " |")
    return "\n".join(lines)


def paired_table(rows: dict) -> str:
    """Markdown table of `measure()`'s rows, one row per profile, each cell `force sensor / estimate`."""
    lines = [
        "| profile | " + " | ".join(c[0] for c in COLUMNS) + " |",
        "| --- |" + " ---: |" * len(COLUMNS),
    ]
    for profile in dict.fromkeys(p for p, _ in rows):
        sensor, estimate = rows[profile, "force sensor"], rows[profile, "estimate"]
        cells = (f"{_cell(sensor, *c[1:])} / {_cell(estimate, *c[1:])}" for c in COLUMNS)
        lines.append(f"| {profile} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@functools.cache
def measure(profiles=PROFILES) -> dict:
    """{(profile, "force sensor" | "estimate"): metrics} for both loops on each profile (computed
    once per process: the README check and the closed-loop tests share it)."""
    return {
        (profile, loop): tracking(run(profile, sensorless))
        for profile in profiles
        for loop, sensorless in (("force sensor", False), ("estimate", True))
    }


SYSTEM = Path(__file__).resolve().parent.parent / "tests" / "systems" / "EmbSensorless.ssd"
"""The sensorless SSP system, for masters that step both FMUs together."""
_SSP = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription", "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
JACOBI_PROCESS_NOISE = float(
    ET.parse(SYSTEM).find(".//ssd:Component[@name='estimator']//ssv:Parameter[@name='process_noise']/ssv:Real", _SSP).get("value")
)
"""The estimator's process_noise bound in SYSTEM: it weights the torque model about a fifth as
much as the calibration's."""
JACOBI_SYSTEM_RUN = f"estimate, one step more, process_noise {JACOBI_PROCESS_NOISE:g} (SSP system)"
"""The run of JACOBI_RUNS that SYSTEM's bindings make."""
JACOBI_RUNS = {
    "estimate, fmpy order": (False, None),
    "estimate, one step more": (True, None),
    JACOBI_SYSTEM_RUN: (True, {"process_noise": JACOBI_PROCESS_NOISE}),
}
"""The loop on the estimate on stepwise with a Jacobi master's extra step of delay (docs/compatibility.md)."""


@functools.cache
def measure_jacobi() -> dict:
    """{("stepwise", run name): metrics} of JACOBI_RUNS (computed once per process)."""
    return {
        ("stepwise", name): tracking(run("stepwise", True, None, parameters, delayed))
        for name, (delayed, parameters) in JACOBI_RUNS.items()
    }


def rmse_ratio(rows: dict, profile: str) -> float:
    """Tracking RMSE of the loop on the estimate over the loop on the force sensor."""
    return rows[profile, "estimate"]["rmse"] / rows[profile, "force sensor"]["rmse"]


# ------------------------------------------------------------------------ sensor faults

FAULT_PROFILE_END = 8.0
"""The fault runs co-simulate the first seconds of the stepwise profile [s]."""
FAULT_ONSET, FAULT_DURATION = 4.092, 0.3
"""Each fault's start, in the apply from 1.25 to 7 kN, and its length [s]."""
FAULT_SETTLE = 0.5
"""The hold error is judged from this long after the fault has cleared [s] ..."""
FAULT_HOLD_END = 5.05
"""... to the end of the 7 kN hold [s]."""
FAULTS = {
    1: ("stuck", 1.0),
    2: ("offset +2 A", 2.0),
    3: ("gain x1.2", 1.2),
    4: ("NaN", 1.0),
    5: ("zero", 1.0),
    6: ("jump +1 rad", 1.0),
    7: ("frozen encoder", 1.0),
}
"""The plant's `fault_kind` -> (the table's name, `fault_magnitude`)."""
FAULT_PEAK = 1.2
"""Target: the exact force peaks at most this times the largest demand."""
FAULT_HOLD_MARGIN = 150.0
"""Target: the hold error after a fault at most this above the fault-free run's [N]."""


UNREPORTED = "frozen encoder, not reported"
"""The frozen encoder once more, the estimator's fault_status not passed to the plant."""


def fault_demand() -> np.ndarray:
    """The demand of the fault runs: the first FAULT_PROFILE_END seconds of stepwise."""
    return cosim.profile("stepwise")[: int(FAULT_PROFILE_END / cosim.H)]


def fault_parameters(kind: int) -> dict:
    """The plant's parameters of fault `kind` of the fault runs."""
    return {
        "fault_kind": kind,
        "fault_start": FAULT_ONSET,
        "fault_duration": FAULT_DURATION,
        "fault_magnitude": FAULTS[kind][1],
    }


def run_fault(kind: int | None, report: bool = True) -> dict:
    """The loop on the estimate over the fault runs' stretch, with fault `kind` (None: none),
    the estimator's fault_status passed to the plant's sensor_fault_status if `report`."""
    demand = fault_demand()
    fault = {} if kind is None else fault_parameters(kind)
    parameters = {"feedback_source": 1, **fault}
    return cosim.cosimulate(demand, parameters, None, force_feedback=lambda _k, row: row[ESTIMATE], report_faults=report)


def fault_tracking(recording: dict) -> tuple[float, float]:
    """(peak force / largest demand, mean |F - d| over the rest of the hold after the fault)."""
    f, d, t = recording["clamp_force"], recording["force_demand"], recording["time"]
    after = (t > FAULT_ONSET + FAULT_DURATION + FAULT_SETTLE) & (t < FAULT_HOLD_END)
    return float(f.max() / d.max()), float(np.mean(np.abs(f[after] - d[after])))


@functools.cache
def measure_faults() -> dict:
    """{fault kind, None for the fault-free run, UNREPORTED: `fault_tracking`} (computed once
    per process: the docs check and the fault tests share it)."""
    rows = {kind: fault_tracking(run_fault(kind)) for kind in (None, *FAULTS)}
    rows[UNREPORTED] = fault_tracking(run_fault(7, report=False))
    return rows


def fault_free(rows: dict) -> str:
    """The fault-free run's figures: peak ratio, hold error."""
    peak, error = rows[None]
    return f"{peak:.3f}, {error:.0f} N"


def fault_table(rows: dict) -> str:
    """Markdown table of `measure_faults()`'s rows, one column per fault, figures beyond
    their target (FAULT_PEAK, FAULT_HOLD_MARGIN) in bold."""
    peak = lambda p: f"**{p:.3f}**" if p > FAULT_PEAK else f"{p:.3f}"
    limit = rows[None][1] + FAULT_HOLD_MARGIN
    error = lambda e: f"**{e:.0f}**" if e > limit else f"{e:.0f}"
    columns = [*FAULTS, UNREPORTED]
    return "\n".join(
        [
            "| fault | " + " | ".join(FAULTS[k][0] if k in FAULTS else k for k in columns) + " |",
            "|---|" + "---|" * len(columns),
            f"| peak / largest demand (target {FAULT_PEAK:g}) | " + " | ".join(peak(rows[k][0]) for k in columns) + " |",
            f"| hold error after [N] (target fault-free + {FAULT_HOLD_MARGIN:.0f}) | " + " | ".join(error(rows[k][1]) for k in columns) + " |",
        ]
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profiles", nargs="*", default=PROFILES)
    parser.add_argument("--faults", action="store_true", help="the sensor-fault table instead")
    args = parser.parse_args(argv)
    if args.faults:
        rows = measure_faults()
        print(f"fault-free: {fault_free(rows)}\n\n{fault_table(rows)}")
        return 0
    print(table(measure(tuple(args.profiles))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
