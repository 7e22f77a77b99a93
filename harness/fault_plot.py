"""One sensor-fault episode co-simulated through fmpy and plotted (docs/faults.md): the plant
FMU with an injected fault (`fault_kind`, docs/plant.md), the estimator FMU with its fault
detector on; demand, exact force, fused estimate and stiffness model, the sensor readings, and
`fault_status`.

    python -m harness.fault_plot --kind 5 --start 8.0 --duration 0.2 --window 7.8 8.6 --out docs/fault-episode.png
"""

import argparse
from pathlib import Path

import numpy as np

from harness import cosim

KINDS = {
    1: "current sensor stuck",
    2: "current offset",
    3: "current gain error",
    4: "current dropout to NaN",
    5: "current dropout to zero",
    6: "encoder count jump",
    7: "encoder stuck",
    8: "force sensor stuck",
    9: "force sensor offset",
}


def run(profile: str, plant_parameters: dict, t_end: float) -> dict:
    """The two FMUs over the profile up to t_end, in the harness's order; per sample the plant's
    readings and exact force, the estimator's outputs and fault_status."""
    demand = cosim.profile(profile)[: int(round(t_end / cosim.H))]
    names = ("clamp_force", "clamp_force_stiffness", "clamp_force_torque")
    with cosim.Slave(cosim.PLANT_FMU, "plant", plant_parameters) as plant, cosim.Slave(cosim.ESTIMATOR_FMU, "estimator") as est:
        p_demand = plant.reals(["force_demand"])
        p_out = plant.reals(cosim.PLANT_OUTPUTS)
        e_in = est.reals(["motor_angle", "motor_current_q"])
        e_out = est.reals(names)
        rows = np.empty((len(demand), 3 + len(cosim.PLANT_OUTPUTS) + len(names)))
        for k, d in enumerate(demand):
            t = k * cosim.H
            p_demand.set(d)
            out = p_out.get()
            e_in.set(out[0], out[1])
            est.do_step(t, cosim.H)
            rows[k] = [t, d, est.get_integer("fault_status"), *out, *e_out.get()]
            plant.do_step(t, cosim.H)
    columns = ("time", "force_demand", "fault_status") + cosim.PLANT_OUTPUTS + ("estimate", "stiffness", "torque")
    return {c: rows[:, i] for i, c in enumerate(columns)}


def plot(rec: dict, window: tuple, fault: tuple, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keep = (rec["time"] >= window[0]) & (rec["time"] < window[1])
    r = {c: v[keep] for c, v in rec.items()}
    t = r["time"]
    fig, axes = plt.subplots(4, 1, figsize=(11, 9), sharex=True, height_ratios=(1.6, 1, 1, 0.6))
    axes[0].plot(t, r["force_demand"] / 1e3, lw=1.0, color="0.6", label="demand")
    axes[0].plot(t, r["clamp_force"] / 1e3, lw=1.2, color="k", label="exact force")
    axes[0].plot(t, r["estimate"] / 1e3, lw=1.0, color="C0", label="clamp_force (fused, with fallback)")
    axes[0].plot(t, r["stiffness"] / 1e3, lw=0.8, ls="--", color="C2", label="stiffness model")
    axes[0].set_ylabel("force [kN]")
    axes[0].legend(loc="upper left", ncols=2, frameon=False, fontsize=8)
    axes[1].plot(t, r["motor_current_q"], lw=0.6, color="C3", label="motor_current_q (as read)")
    axes[1].set_ylabel("current [A]")
    axes[1].legend(loc="upper left", frameon=False, fontsize=8)
    axes[2].plot(t, r["motor_angle"], lw=0.8, color="C4", label="motor_angle (as read)")
    axes[2].set_ylabel("angle [rad]")
    axes[2].legend(loc="upper left", frameon=False, fontsize=8)
    axes[3].step(t, r["fault_status"], where="post", color="C1", lw=1.2)
    axes[3].set_yticks([0, 1, 2, 3])
    axes[3].set_ylabel("fault_status")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.axvspan(fault[0], fault[1], color="C1", alpha=0.12, lw=0)
        ax.grid(True, lw=0.3)
        ax.margins(x=0)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="stepwise")
    parser.add_argument("--kind", type=int, default=5, choices=sorted(KINDS))
    parser.add_argument("--start", type=float, default=8.0)
    parser.add_argument("--duration", type=float, default=0.2)
    parser.add_argument("--magnitude", type=float, default=1.0)
    parser.add_argument("--window", type=float, nargs=2, default=(7.8, 8.6))
    parser.add_argument("--out", type=Path, default=Path("docs/fault-episode.png"))
    args = parser.parse_args(argv)
    fault = {"fault_kind": args.kind, "fault_start": args.start, "fault_duration": args.duration, "fault_magnitude": args.magnitude}
    rec = run(args.profile, fault, args.window[1])
    title = f"{KINDS[args.kind]} on [{args.start:g} s, {args.start + args.duration:g} s) ({args.profile} profile, fmpy, 0.2 ms)"
    plot(rec, tuple(args.window), (args.start, args.start + args.duration), title, args.out)
    status = rec["fault_status"]
    onset = np.flatnonzero((rec["time"] >= args.start) & (status != 0))
    if len(onset):
        print(f"fault_status {int(status[onset[0]])} at {rec['time'][onset[0]]:.4f} s ({(rec['time'][onset[0]] - args.start) * 1e3:.1f} ms after the onset)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
