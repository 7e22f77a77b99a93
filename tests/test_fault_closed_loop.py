"""Sensor faults with the brake's force loop closed on the estimate (plant feedback_source = 1;
the runs and their metrics: `harness.closed_loop.measure_faults`, whose figures docs/faults.md
prints): each current and encoder fault of the plant's fault injection, 0.3 s long from 4.092 s
in the stepwise profile's apply from 1.25 to 7 kN (first 8 s of the profile, fmpy, 0.2 ms). The
brake stays controllable: the exact force peaks at most 1.2 x the largest demand, and over the
rest of the 7 kN hold (from 0.5 s after the fault) it tracks the demand as well as without the
fault, within 150 N of mean |F - d|. The loop carries the estimator's `fault_status` to the
plant's `sensor_fault_status` as well: on a reported encoder fault its speed loop runs on the
back-EMF speed, its speed commands limited (unreported, a frozen encoder drives the speed loop,
on the same encoder, beyond the peak target: the last test)."""

import pytest

from harness import closed_loop


@pytest.fixture(scope="module")
def faults(plant_fmu, estimator_fmu) -> dict:
    """{fault kind, None: fault-free: (peak ratio, hold error)}, shared with the docs check."""
    return closed_loop.measure_faults()


@pytest.mark.parametrize("kind", sorted(closed_loop.FAULTS))
def test_a_fault_leaves_the_sensorless_brake_controllable(kind, faults, report):
    peak, error = faults[kind]
    clean = faults[None]
    report(
        f"sensorless loop, fault kind {kind}",
        f"peak {peak:.3f} x the largest demand; hold error after the fault {error:.0f} N (fault-free {clean[1]:.0f} N)",
    )
    assert peak <= closed_loop.FAULT_PEAK
    assert error <= clean[1] + closed_loop.FAULT_HOLD_MARGIN


def test_unreported_a_frozen_encoder_is_not_survived(faults):
    """Without the estimator's verdict the plant's speed loop runs on the frozen encoder: what
    passing fault_status to the plant buys."""
    assert faults[closed_loop.UNREPORTED][0] > closed_loop.FAULT_PEAK
