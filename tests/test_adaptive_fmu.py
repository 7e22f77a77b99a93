"""The adaptive mode through the packaged FMU (docs/adaptive.md): `estimator_mode` and the curve
outputs through fmpy, both modes fed the same plant in one co-simulation."""

import numpy as np
import pytest

from harness import cosim

SECONDS = 12.0  # of stepwise: three apply/release cycles and more


def run_both(plant_parameters):
    """Stepwise for SECONDS on the plant, two estimators (mode 0, mode 1) on the same inputs;
    returns {mode: (clamp_force, contact_angle_estimate, stiffness_scale_estimate)} and the
    exact force."""
    table = cosim.profile_table("stepwise")
    n = int(round(SECONDS / cosim.H))
    names = ["clamp_force", "contact_angle_estimate", "stiffness_scale_estimate"]
    plant = cosim.Slave(cosim.PLANT_FMU, "plant", plant_parameters)
    estimators = [cosim.Slave(cosim.ESTIMATOR_FMU, f"mode{m}", {"estimator_mode": m}) for m in (0, 1)]
    try:
        demand = plant.reals(["force_demand"])
        outputs = plant.reals(["motor_angle", "motor_current_q", "clamp_force"])
        inputs = [e.reals(["motor_angle", "motor_current_q"]) for e in estimators]
        results = [e.reals(names) for e in estimators]
        rows = np.empty((2, n, 3))
        exact = np.empty(n)
        for k in range(n):
            t = k * cosim.H
            demand.set(table[k, 1])
            angle, current, exact[k] = outputs.get()
            for m, e in enumerate(estimators):
                inputs[m].set(angle, current)
                e.do_step(t, cosim.H)
                rows[m, k] = results[m].get()
            plant.do_step(t, cosim.H)
    finally:
        for s in [plant, *estimators]:
            s.close()
    return rows, exact


def test_method_mode_reports_the_calibrated_curve_and_adaptive_mode_tracks_an_encoder_offset():
    rows, exact = run_both({"encoder_offset": 2.0})
    method, adaptive = rows
    with cosim.Slave(cosim.ESTIMATOR_FMU, "p") as e:
        calibrated = e.fmu.getReal([e.vr("contact_angle")])[0]
    assert np.all(method[:, 1] == calibrated) and np.all(method[:, 2] == 1.0)
    # Mode 1: the calibrated curve until the first fit, then a contact angle moved the right way.
    assert adaptive[0, 1] == calibrated and adaptive[0, 2] == 1.0
    assert adaptive[-1, 1] > calibrated + 0.3, (adaptive[-1], calibrated)
    assert np.all(np.isfinite(adaptive))
    # The last 4 s: the adaptive estimate is closer to the exact force than the method's.
    tail = slice(-int(4.0 / cosim.H), None)
    error = [np.sqrt(np.mean((r[tail, 0] - exact[tail]) ** 2)) for r in rows]
    assert error[1] < 0.5 * error[0], error


def test_an_unknown_mode_is_refused():
    with pytest.raises(Exception):
        cosim.Slave(cosim.ESTIMATOR_FMU, "bad", {"estimator_mode": 2})
