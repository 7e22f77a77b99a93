"""Sensor faults with the brake's force loop closed on the estimate (plant feedback_source = 1,
harness/closed_loop.py; docs/faults.md): each current and encoder fault of the plant's fault
injection, 0.3 s long from 4.092 s in the stepwise profile's apply from 1.25 to 7 kN (first 8 s
of the profile, fmpy, 0.2 ms). The brake stays controllable: the exact force peaks at most 1.2 x
the largest demand, and over the rest of the 7 kN hold (from 0.5 s after the fault) it tracks
the demand as well as without the fault, within 150 N of mean |F - d|. A frozen encoder is not
survived: the plant's own speed loop runs on the same encoder."""

import numpy as np
import pytest

from harness import closed_loop, cosim

H = cosim.H
DEMAND = cosim.profile("stepwise")[: int(8.0 / H)]
ONSET, DURATION = 4.092, 0.3
FAULTS = {1: 1.0, 2: 2.0, 3: 1.2, 4: 1.0, 5: 1.0, 6: 1.0, 7: 1.0}  # kind -> magnitude


def sensorless(fault: dict) -> dict:
    p = {"feedback_source": 1, **fault}
    return cosim.cosimulate(DEMAND, p, None, force_feedback=lambda _k, row: row[closed_loop.ESTIMATE])


def tracking(rec: dict) -> tuple[float, float]:
    """(peak force / largest demand, mean |F - d| over the rest of the hold after the fault)."""
    f, d, t = rec["clamp_force"], rec["force_demand"], rec["time"]
    after = (t > ONSET + DURATION + 0.5) & (t < 5.05)
    return f.max() / d.max(), float(np.mean(np.abs(f[after] - d[after])))


@pytest.fixture(scope="module")
def clean(plant_fmu, estimator_fmu) -> tuple[float, float]:
    return tracking(sensorless({}))


@pytest.mark.parametrize(
    "kind",
    [
        *sorted(k for k in FAULTS if k != 7),
        pytest.param(
            7,
            marks=pytest.mark.xfail(
                strict=True,
                reason="measured: a frozen encoder drives the plant's speed loop (on the same encoder) "
                "to a 2.65 x peak; the estimator cannot close the loop the plant itself opens",
            ),
        ),
    ],
)
def test_a_fault_leaves_the_sensorless_brake_controllable(kind, clean, report):
    fault = {"fault_kind": kind, "fault_start": ONSET, "fault_duration": DURATION, "fault_magnitude": FAULTS[kind]}
    peak, error = tracking(sensorless(fault))
    report(
        f"sensorless loop, fault kind {kind}",
        f"peak {peak:.3f} x the largest demand; hold error after the fault {error:.0f} N (fault-free {clean[1]:.0f} N)",
    )
    assert peak <= 1.2
    assert error <= clean[1] + 150.0
