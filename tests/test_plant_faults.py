"""The plant's fault injection (fault_kind, fault_start, fault_duration, fault_magnitude,
docs/plant.md) through fmpy: each kind changes its one sensor reading, from the sample of its
onset, by its magnitude, and only that reading at the onset (the fault then reaches the
controller through that reading); a stuck sensor holds the last reading before the onset; when
the fault clears the reading is the true one again, except the encoder jump, which persists.
One clean and ten faulted runs of 0.6 s."""

import numpy as np
import pytest

from harness import cosim

H = cosim.H
N = int(0.6 / H)
K0, K1 = 1500, 1750  # the faulted samples: [0.3 s, 0.35 s)
# On the sample grid: the first faulted reading is that of t = 0.3 s, the last that of 0.35 s - H.
WINDOW = {"fault_start": K0 * H - 1e-9, "fault_duration": (K1 - K0) * H}
SIGNALS = ("motor_angle", "motor_current_q", "clamp_force_sensor")
FAULTED = {1: 1, 2: 1, 3: 1, 4: 1, 5: 1, 6: 0, 7: 0, 8: 2, 9: 2}  # kind -> index in SIGNALS
MAGNITUDE = {2: 2.0, 3: 1.2, 6: 1.0, 9: 500.0}


def demand(k: int) -> float:
    """Released, a 3 kN apply at 0.05 s, a ramp to 5 kN over [0.3 s, 0.4 s] (the motor moves
    through the fault window), then a hold."""
    t = k * H
    if t < 0.05:
        return 0.0
    return 3000.0 + 2000.0 * min(max((t - 0.3) / 0.1, 0.0), 1.0)


DEMAND = np.array([demand(k) for k in range(N)])


@pytest.fixture(scope="module")
def clean(plant_fmu) -> dict:
    return cosim.run_plant(DEMAND)


@pytest.fixture(scope="module", params=sorted(FAULTED))
def faulted(request, plant_fmu) -> tuple[int, dict]:
    kind = request.param
    return kind, cosim.run_plant(DEMAND, {"fault_kind": kind, "fault_magnitude": MAGNITUDE.get(kind, 1.0), **WINDOW})


def test_a_fault_changes_its_reading_only_from_its_onset_by_its_magnitude(clean, faulted, report):
    kind, rec = faulted
    name = SIGNALS[FAULTED[kind]]
    m = MAGNITUDE.get(kind, 1.0)
    # Before the onset, every output is the clean run's bit for bit.
    for column in cosim.PLANT_OUTPUTS:
        assert np.array_equal(rec[column][:K0], clean[column][:K0]), column
    # At the onset only the faulted reading differs: the physics has not seen it yet.
    for column in cosim.PLANT_OUTPUTS:
        if column != name:
            assert rec[column][K0] == clean[column][K0], column
    got, true = rec[name][K0:K1], clean[name][K0]
    held = clean[name][K0 - 1]
    if kind in (1, 7, 8):
        # Stuck: the last reading before the onset (that of the plant's last internal step, 10 us
        # before it: within a sample's change of the last communicated one) over the whole window.
        assert np.all(got == got[0])
        assert abs(got[0] - held) <= abs(true - held) + {1: 0.5, 7: 0.0, 8: 50.0}[kind]
        assert np.ptp(clean[name][K0:K1]) > {1: 1.0, 7: 1.0, 8: 100.0}[kind]  # the clean signal moved
    elif kind in (2, 6, 9):  # offset, jump
        assert rec[name][K0] - true == pytest.approx(m, abs=1e-9)
    elif kind == 3:  # gain
        assert rec[name][K0] == pytest.approx(m * true, rel=1e-12)
    elif kind == 4:
        assert np.all(np.isnan(got))
    elif kind == 5:
        assert np.all(got == 0.0) and true != 0.0
    # Outside the window the readings are finite, and after it no longer faulted.
    after = rec[name][K1:]
    assert np.all(np.isfinite(rec[name][:K0])) and np.all(np.isfinite(after))
    if kind in (1, 7, 8):
        assert np.ptp(after[:250]) > 0.0
    if kind == 5:
        assert np.all(after[:50] != 0.0)
    # At the end of the run (0.2 s of 5 kN hold after the ramp), the jump persists: the encoder
    # reads the clean run's angle plus the jump; any other kind reads the clean run's angle, both
    # within what the run's other path leaves through the caliper's hysteresis (measured: at most
    # 0.21 rad, after the 10.4 kN overshoot of a stuck force sensor).
    end = slice(N - 250, N)
    offset = np.median(rec["motor_angle"][end] - clean["motor_angle"][end])
    expected = m if kind == 6 else 0.0
    report(
        f"plant fault kind {kind}",
        f"{name}: onset value {rec[name][K0]:.4g} (clean {true:.4g}); end: angle {offset:+.4f} rad from the clean run, "
        f"exact force {np.median(rec['clamp_force'][end]):.0f} N (clean {np.median(clean['clamp_force'][end]):.0f} N)",
    )
    assert abs(offset - expected) < 0.3, offset


def test_a_force_sensor_offset_reaches_the_plants_own_force_loop(plant_fmu, report):
    """A +500 N force-sensor offset from 0.3 s to the end, the force loop on the plant's own
    sensor (feedback_source = 0): the loop holds the reading on the demand, so the exact force
    settles 500 N below it."""
    rec = cosim.run_plant(DEMAND, {"fault_kind": 9, "fault_magnitude": 500.0, "fault_start": 0.3})
    end = slice(N - 250, N)
    gap = np.mean(rec["force_demand"][end] - rec["clamp_force"][end])
    report("plant force-sensor offset +500 N", f"demand - exact force over the last 50 ms: {gap:.0f} N")
    assert gap == pytest.approx(500.0, abs=60.0)
