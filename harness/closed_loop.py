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
  Each is reported as its worst (largest) value over the holds.

    python -m harness.closed_loop [PROFILE ...]    # prints the table of both loops
"""

import argparse
import functools
import sys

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
METRICS = ("rmse", "peak_ratio", "overshoot", "settling", "hold_error", "hold_drift", "hold_reversals")
ESTIMATE = cosim.COLUMNS.index("clamp_force_estimate")


def run(profile: str, sensorless: bool, plant_parameters=None, estimator_parameters=None) -> dict:
    """One co-simulation of `profile` with the force loop on the force sensor or on the estimate."""
    demand = cosim.profile(profile)
    if not sensorless:
        return cosim.cosimulate(demand, plant_parameters, estimator_parameters)
    parameters = {**(plant_parameters or {}), "feedback_source": 1}
    return cosim.cosimulate(demand, parameters, estimator_parameters, force_feedback=lambda _k, row: row[ESTIMATE])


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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("profiles", nargs="*", default=PROFILES)
    args = parser.parse_args(argv)
    print(table(measure(tuple(args.profiles))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
