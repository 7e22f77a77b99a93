"""Co-simulation harness: the plant FMU (EmbPlant) in closed loop with the estimator FMU
(EmbForceEstimator) listening, both through fmpy's FMU2Slave.

Every communication step h = 0.2 ms, in exactly this order (the native bench loop,
`calibration::virtual_bench::record` behind `virtual-bench record --params FILE`, given the
estimator FMU's parameter file, reproduces it bit for bit):

    t = k*h; plant.setReal(force_demand(t)); read the plant outputs at t;
    estimator.setReal(motor_angle, motor_current_q); estimator.doStep(t, h);
    read the estimator outputs; record the row for t; plant.doStep(t, h)

The braking profiles come from `virtual-bench profile NAME` (one definition, in Rust).
`run_plant` runs the plant FMU alone, in the same order.

    python -m harness.cosim PROFILE [--out FILE.csv] [--plot FILE.png]
        [--set-plant name=value ...] [--set-estimator name=value ...]
"""

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2Integer,
    fmi2Real,
    fmi2True,
    fmi2ValueReference,
    free,
)

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = ROOT / "target" / "fmu"
RELEASE_DIR = ROOT / "target" / "release"
ESTIMATOR_FMU = FMU_DIR / "EmbForceEstimator.fmu"
PLANT_FMU = FMU_DIR / "EmbPlant.fmu"
VIRTUAL_BENCH = RELEASE_DIR / "virtual-bench"
EMB_CALIBRATE = RELEASE_DIR / "emb-calibrate"
FMU_PACK = RELEASE_DIR / "fmu-pack"
PARAMS = FMU_DIR / "report" / "params.json"
"""The calibrated parameter file that ./build-fmu packages into the estimator FMU (flat: the
FMU's parameter names to numbers)."""

H = 2e-4
"""Communication step = sample interval of the bench [s]."""

PLANT_OUTPUTS = ("motor_angle", "motor_current_q", "motor_speed", "clamp_force", "clamp_force_sensor")
ESTIMATOR_REAL_OUTPUTS = (
    "clamp_force",
    "clamp_force_stiffness",
    "clamp_force_torque",
    "kalman_gain",
    "error_covariance",
    "innovation",
)
ESTIMATES = ("clamp_force_estimate", "clamp_force_stiffness", "clamp_force_torque")
"""Recorded names of the three force estimates (the fused one is renamed: the plant's
`clamp_force` is the exact force)."""

COLUMNS = (
    ("time", "force_demand")
    + PLANT_OUTPUTS
    + ESTIMATES
    + ("kalman_gain", "error_covariance", "innovation", "estimator_status")
)
"""The recording's CSV columns, in file order (the format the Rust calibration tool reads)."""


def require(path: Path) -> Path:
    """`path` if it exists, else a failure that says how to build it."""
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run ./build-fmu first (it builds the FMUs and the release binaries)")
    return path


def profile_table(name: str) -> np.ndarray:
    """Rows (time, demand [N], vehicle speed [m/s]) of a braking profile at t = k*h (from
    `virtual-bench profile`, which writes the speed column only for the profiles that drive;
    0 for the others)."""
    text = subprocess.run(
        [require(VIRTUAL_BENCH), "profile", name], check=True, capture_output=True, text=True
    ).stdout
    header, *rows = text.splitlines()
    assert header in ("time,force_demand", "time,force_demand,vehicle_speed"), header
    table = np.array([[float(x) for x in row.split(",")] for row in rows])
    if table.shape[1] == 2:
        table = np.column_stack([table, np.zeros(len(table))])
    # The harness computes t = k*h itself; the profile must be sampled on that very grid.
    assert np.array_equal(table[:, 0], np.arange(len(rows)) * H), "virtual-bench profile is not on the k*h grid"
    return table


def profile(name: str) -> np.ndarray:
    """The demand [N] of a braking profile at t = k*h, k = 0, 1, ... (from `virtual-bench profile`)."""
    return profile_table(name)[:, 1]


def vehicle_speed(name: str) -> np.ndarray:
    """The vehicle speed [m/s] of a braking profile at t = k*h (0 for the bench profiles)."""
    return profile_table(name)[:, 2]


def parse_assignments(items) -> dict:
    """`["name=value", ...]` -> {name: value}; values are converted by the variable's type."""
    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"expected name=value, got {item!r}")
        out[name.strip()] = value.strip()
    return out


class Slave:
    """One FMU instance, initialised with optional parameters and ready to step. Variables are
    looked up by name in its modelDescription.xml; the hot calls use fmpy's fmi2* functions on
    preallocated arrays (fmpy raises on fmi2Error/fmi2Fatal, the returned status is kept)."""

    def __init__(self, fmu: Path, instance_name: str, parameters: dict | None = None, logger=None):
        self.path = require(fmu)
        self.model_description = read_model_description(str(fmu))
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.unzip_dir = extract(str(fmu))
        self.fmu = FMU2Slave(
            guid=self.model_description.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=self.model_description.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=callbacks(logger or stderr_logger))
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (parameters or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()

    def vr(self, name: str) -> int:
        if name not in self.variables:
            raise KeyError(f"{self.path.name} has no variable {name!r}")
        return self.variables[name].valueReference

    def set(self, name: str, value) -> None:
        """Set a parameter or input by name, converted to the variable's type."""
        variable = self.variables.get(name)
        if variable is None or variable.causality not in ("parameter", "input"):
            raise KeyError(f"{self.path.name} has no parameter or input {name!r}")
        if variable.type == "Real":
            self.fmu.setReal([variable.valueReference], [float(value)])
        elif variable.type == "Integer":
            self.fmu.setInteger([variable.valueReference], [int(value)])
        elif variable.type == "Boolean":
            self.fmu.setBoolean([variable.valueReference], [str(value).lower() in ("1", "true")])
        else:
            raise TypeError(f"{name} is of type {variable.type}")

    def reals(self, names) -> "Reals":
        return Reals(self, names)

    def do_step(self, t: float, h: float) -> int:
        """fmi2DoStep; returns the status (fmi2OK = 0, fmi2Warning = 1)."""
        return self.fmu.fmi2DoStep(self.fmu.component, t, h, fmi2True)

    def get_integer(self, name: str) -> int:
        return self.fmu.getInteger([self.vr(name)])[0]

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.unzip_dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


STATUS_NAMES = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
"""fmi2Status by value, for the log lines."""


def stderr_logger(status, category, message) -> None:
    """A slave's logger unless told otherwise: the FMU's log lines go to stderr, so that what a
    command prints on stdout (tables, CSV) stays clean."""
    name = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else status
    print(f"[{name}] {category}: {message}", file=sys.stderr)


def callbacks(logger) -> fmi2CallbackFunctions:
    """FMI callbacks whose logger calls `logger(status, category, message)`.

    The project's FMUs pass each message as the format string itself, every '%' doubled, with
    no arguments (fmi2/src/logger.rs), so the message is undoubled here and fmpy's native
    formatting proxy is not used: that proxy (`fmpy.logging.addLoggerProxy`) holds one
    process-wide logger, which these callbacks would overwrite for every later instance, fmpy's
    default ones included, and leave dangling once freed (a crash at the next message)."""

    def log(_env, _instance, status, category, message):
        logger(status, category.decode(), message.decode().replace("%%", "%"))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(log)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    return callbacks


class Reals:
    """A fixed set of Real variables of one slave, set or read with one preallocated call."""

    def __init__(self, slave: Slave, names):
        self.fmu = slave.fmu
        self.n = len(names)
        self.vrs = (fmi2ValueReference * self.n)(*(slave.vr(n) for n in names))
        self.values = (fmi2Real * self.n)()

    def set(self, *values: float) -> None:
        self.values[:] = values
        self.fmu.fmi2SetReal(self.fmu.component, self.vrs, self.n, self.values)

    def get(self) -> list:
        self.fmu.fmi2GetReal(self.fmu.component, self.vrs, self.n, self.values)
        return self.values[:]


def cosimulate(demand, plant_parameters=None, estimator_parameters=None, force_feedback=None, speed=None, report_faults=True) -> dict:
    """Runs len(demand) communication steps and returns the recording as {column: array}, the
    columns COLUMNS and the estimator's `fault_status`.

    `force_feedback(k, row)`, if given, sets the plant's `force_feedback` input from the row
    recorded at step k (used with `feedback_source = 1`), right before the plant's doStep, and
    (unless `report_faults` is false) the estimator's `fault_status` of step k its
    `sensor_fault_status`.
    `speed`, if given, is the plant's `vehicle_speed` input per step, set with the demand."""
    demand = np.asarray(demand, dtype=float)
    n = len(demand)
    speed = np.zeros(n) if speed is None else np.asarray(speed, dtype=float)
    plant = Slave(PLANT_FMU, "plant", plant_parameters)
    estimator = Slave(ESTIMATOR_FMU, "estimator", estimator_parameters)
    try:
        p_demand = plant.reals(["force_demand", "vehicle_speed"])
        p_feedback = plant.reals(["force_feedback"])
        p_out = plant.reals(PLANT_OUTPUTS)
        e_in = estimator.reals(["motor_angle", "motor_current_q"])
        e_out = estimator.reals(ESTIMATOR_REAL_OUTPUTS)
        e_status_vr = (fmi2ValueReference * 2)(estimator.vr("estimator_status"), estimator.vr("fault_status"))
        e_status = (fmi2Integer * 2)()
        p_fault_vr = (fmi2ValueReference * 1)(plant.vr("sensor_fault_status"))
        p_fault = (fmi2Integer * 1)()
        pfmu = plant.fmu
        efmu = estimator.fmu
        rows = np.empty((n, len(COLUMNS)))
        faults = np.empty(n, dtype=int)
        for k in range(n):
            t = k * H
            p_demand.set(demand[k], speed[k])
            outputs = p_out.get()
            e_in.set(outputs[0], outputs[1])
            estimator.do_step(t, H)
            estimates = e_out.get()
            efmu.fmi2GetInteger(efmu.component, e_status_vr, 2, e_status)
            rows[k] = [t, demand[k], *outputs, *estimates, e_status[0]]
            faults[k] = e_status[1]
            if force_feedback is not None:
                p_feedback.set(force_feedback(k, rows[k]))
                if report_faults:
                    p_fault[0] = e_status[1]
                    pfmu.fmi2SetInteger(pfmu.component, p_fault_vr, 1, p_fault)
            plant.do_step(t, H)
    finally:
        estimator.close()
        plant.close()
    return {**{name: rows[:, i].copy() for i, name in enumerate(COLUMNS)}, "fault_status": faults}


PLANT_COLUMNS = ("time", "force_demand") + PLANT_OUTPUTS
"""Columns of a plant-only run."""


def run_plant(demand, parameters=None, force_feedback=None) -> dict:
    """The plant FMU alone over len(demand) communication steps, in the order of `cosimulate`
    (set the demand, read the outputs at t, record, optionally set `force_feedback(k, row)`,
    doStep); returns {column: array} of PLANT_COLUMNS."""
    demand = np.asarray(demand, dtype=float)
    n = len(demand)
    with Slave(PLANT_FMU, "plant", parameters) as plant:
        p_demand = plant.reals(["force_demand"])
        p_feedback = plant.reals(["force_feedback"])
        p_out = plant.reals(PLANT_OUTPUTS)
        rows = np.empty((n, len(PLANT_COLUMNS)))
        for k in range(n):
            t = k * H
            p_demand.set(demand[k])
            rows[k] = [t, demand[k], *p_out.get()]
            if force_feedback is not None:
                p_feedback.set(force_feedback(k, rows[k]))
            plant.do_step(t, H)
    return {name: rows[:, i].copy() for i, name in enumerate(PLANT_COLUMNS)}


def run_estimator(fmu: Path, angle, current, step: float, parameters=None, logger=None) -> dict:
    """An estimator FMU alone on recorded inputs: for sample k, set motor_angle[k] and
    motor_current_q[k] (NaN passed as is), fmi2DoStep(k*step, step), read the outputs; returns
    {output name: array} of ESTIMATOR_REAL_OUTPUTS, `estimator_status` and `do_step_status`."""
    angle, current = np.asarray(angle, dtype=float), np.asarray(current, dtype=float)
    n = len(angle)
    with Slave(fmu, "estimator", parameters, logger=logger) as estimator:
        inputs = estimator.reals(["motor_angle", "motor_current_q"])
        outputs = estimator.reals(ESTIMATOR_REAL_OUTPUTS)
        status_vr = (fmi2ValueReference * 1)(estimator.vr("estimator_status"))
        code = (fmi2Integer * 1)()
        efmu = estimator.fmu
        reals, codes, statuses = np.empty((n, len(ESTIMATOR_REAL_OUTPUTS))), np.empty(n, int), np.empty(n, int)
        for k in range(n):
            inputs.set(angle[k], current[k])
            statuses[k] = estimator.do_step(k * step, step)
            reals[k] = outputs.get()
            efmu.fmi2GetInteger(efmu.component, status_vr, 1, code)
            codes[k] = code[0]
    out = {name: reals[:, i].copy() for i, name in enumerate(ESTIMATOR_REAL_OUTPUTS)}
    out["estimator_status"], out["do_step_status"] = codes, statuses
    return out


def run_profile(name: str, plant_parameters=None, estimator_parameters=None) -> dict:
    table = profile_table(name)
    return cosimulate(table[:, 1], plant_parameters, estimator_parameters, speed=table[:, 2])


def rmse(recording: dict) -> dict:
    """RMSE [N] of the three estimates against the exact clamp force."""
    exact = recording["clamp_force"]
    return {name: float(np.sqrt(np.mean((recording[name] - exact) ** 2))) for name in ESTIMATES}


def rmse_table(recording: dict) -> str:
    lines = [f"{'estimate':<24}{'RMSE [N]':>12}"]
    lines += [f"{name:<24}{value:>12.2f}" for name, value in rmse(recording).items()]
    return "\n".join(lines)


def write_csv(recording: dict, path: Path) -> None:
    """The recording as CSV: header of COLUMNS, floats in repr (shortest round trip), the
    status as an integer."""
    columns = [recording[name] for name in COLUMNS]
    with open(path, "w", newline="") as f:
        f.write(",".join(COLUMNS) + "\n")
        for row in zip(*columns):
            f.write(",".join(repr(float(x)) for x in row[:-1]) + f",{int(row[-1])}\n")


def read_csv(path: Path) -> dict:
    """A recording CSV (this harness's or the native `virtual-bench record`'s) as {column: array}."""
    with open(path) as f:
        header = f.readline().strip().split(",")
        data = np.loadtxt(f, delimiter=",", ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def plot(recording: dict, path: Path, title: str, contact_angle: float | None = None) -> None:
    """Demand and exact force, motor angle and measured q-current over time (one PNG);
    `contact_angle` [rad], if given, is marked on the angle axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = recording["time"]
    fig, axes = plt.subplots(3, 1, figsize=(12, 8.5), sharex=True, height_ratios=(1.3, 1, 1))
    axes[0].plot(t, recording["force_demand"] / 1e3, lw=1.0, color="C0", label="force demand")
    axes[0].plot(t, recording["clamp_force"] / 1e3, lw=0.8, color="C1", label="exact clamp force")
    axes[0].set_ylabel("force [kN]")
    axes[0].legend(loc="upper left", ncols=2, frameon=False)
    axes[1].plot(t, recording["motor_angle"], lw=0.8, color="C2", label="encoder angle")
    if contact_angle is not None:
        axes[1].axhline(contact_angle, lw=0.8, ls="--", color="0.4", label=f"pad contact ({contact_angle:.2f} rad)")
    axes[1].set_ylabel("motor angle [rad]")
    axes[1].legend(loc="upper left", ncols=2, frameon=False)
    axes[2].plot(t, recording["motor_current_q"], lw=0.4, color="C3", label="measured q-axis current")
    axes[2].set_ylabel("q-axis current [A]")
    axes[2].set_xlabel("time [s]")
    axes[2].legend(loc="upper left", frameon=False)
    for ax in axes:
        ax.grid(True, lw=0.3)
        ax.margins(x=0)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def contact_angle(plant_parameters: dict | None = None) -> float:
    """air_gap / gamma [rad] of the plant FMU: its start values with `plant_parameters` applied."""
    starts = {v.name: v.start for v in read_model_description(str(require(PLANT_FMU))).modelVariables}
    values = {**starts, **(plant_parameters or {})}
    return float(values["air_gap"]) / float(values["gamma"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m harness.cosim", description=__doc__.split("\n\n")[0])
    parser.add_argument("profile", help="stepwise, ramp, abs, panic, random, city or downhill")
    parser.add_argument("--out", type=Path, help="write the recording as CSV")
    parser.add_argument("--plot", type=Path, help="plot demand, force, angle and current as PNG")
    parser.add_argument("--set-plant", action="append", metavar="NAME=VALUE", help="plant FMU parameter")
    parser.add_argument("--set-estimator", action="append", metavar="NAME=VALUE", help="estimator FMU parameter")
    args = parser.parse_args(argv)
    plant_parameters = parse_assignments(args.set_plant)
    recording = run_profile(args.profile, plant_parameters, parse_assignments(args.set_estimator))
    if args.out:
        write_csv(recording, args.out)
    if args.plot:
        title = f"EmbPlant + EmbForceEstimator co-simulation through fmpy: {args.profile} profile"
        plot(recording, args.plot, title, contact_angle(plant_parameters))
    print(f"{args.profile}: {len(recording['time'])} samples")
    print(rmse_table(recording))
    return 0


if __name__ == "__main__":
    sys.exit(main())
