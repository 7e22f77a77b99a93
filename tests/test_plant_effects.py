"""The drifts and effects of a real brake in the plant FMU (EmbPlant), each measured through
fmpy against its documented magnitude (the start values of the FMU's modelDescription.xml):
braking heat and pad wear, the winding's copper-loss heating, what the winding temperature does to
the torque constant and the grease friction, what temperature and wear do to the caliper, contact-point scatter
and knock-back, disc thickness variation, the force sensor's lag and placement hysteresis,
the current sensor's offset drift and ripple, the encoder's zero error, the tunable parameters, the hold modes and the step rule. Runs are
short (0.3-12 s of plant time each). The measured figures are printed in the terminal summary."""

import numpy as np
import pytest

from harness import cosim

H = cosim.H
OUTPUTS = cosim.PLANT_OUTPUTS + (
    "brake_temperature",
    "motor_temperature",
    "total_pad_wear",
    "contact_angle",
    "effective_stiffness_scale",
)


@pytest.fixture(scope="module")
def params(plant_fmu) -> dict:
    md = cosim.read_model_description(str(plant_fmu))
    return {
        v.name: float(v.start) if v.type == "Real" else int(v.start)
        for v in md.modelVariables
        if v.causality == "parameter"
    }


def run(n, demand, parameters=None, speed=0.0, feedback=None, between=None, times=None) -> dict:
    """The plant FMU over n steps of H: `demand(k)` and `speed(k)` (or constants) set before
    step k, `feedback(k, row)` sets force_feedback (with feedback_source = 1), `between(k,
    slave)` may set tunables; `times` (t_k, h_k) replaces t = k*H. Returns {name: array}."""
    at = lambda f, k: f(k) if callable(f) else f
    with cosim.Slave(cosim.PLANT_FMU, "plant", parameters) as plant:
        inputs = plant.reals(["force_demand", "vehicle_speed"])
        fb = plant.reals(["force_feedback"])
        out = plant.reals(OUTPUTS)
        rows = np.empty((n, len(OUTPUTS) + 1))
        for k in range(n):
            t, h = (k * H, H) if times is None else times[k]
            inputs.set(at(demand, k), at(speed, k))
            if between is not None:
                between(k, plant)
            rows[k] = [t, *out.get()]
            if feedback is not None:
                fb.set(feedback(k, rows[k]))
            assert plant.do_step(t, h) == 0
    return {name: rows[:, i].copy() for i, name in enumerate(("time",) + OUTPUTS)}


def first_contact_angles(rec: dict) -> np.ndarray:
    """The encoder angle at each first sample with force after a released stretch."""
    f = rec["clamp_force"] > 0
    starts = np.flatnonzero(f[1:] & ~f[:-1]) + 1
    return rec["motor_angle"][starts]


def applies(n_applies: int, level: float = 1000.0) -> callable:
    """Demand of n_applies applies of 0.25 s to `level`, each followed by 0.35 s released."""
    period = int(0.6 / H)
    return lambda k: level if (k % period) < int(0.25 / H) and k < n_applies * period else 0.0


# ------------------------------------------------------------------------------ heat and wear


def test_braking_heats_and_wears_the_pads(params, report):
    """Drag braking at 3 kN and 20 m/s for 10 s: the brake temperature rises by the friction
    work 2 mu F r_f v / r_w over the heat capacity less the cooling, and the pads wear by
    wear_rate times that work; reversing at 20 m/s the same."""
    p = params
    v = 20.0
    rec = run(int(10.0 / H), 3000.0, speed=v)
    work = np.sum(2 * p["pad_friction"] * p["friction_radius"] / p["wheel_radius"] * v * rec["clamp_force"] * H)
    temperature = rec["brake_temperature"] - p["initial_brake_temperature"]
    # Cooling over the run: the exact first-order node against the mean excess temperature.
    cooling = np.sum((rec["brake_temperature"] - p["ambient_temperature"]) * H) * p["brake_heat_capacity"] / p["brake_cooling_tau"]
    expected = (work - cooling) / p["brake_heat_capacity"]
    assert temperature[-1] == pytest.approx(expected, rel=0.01)
    assert 20.0 < temperature[-1] < 80.0
    assert rec["total_pad_wear"][-1] == pytest.approx(p["wear_rate"] * work, rel=0.01)
    # Reversing at that speed brakes alike (only the speed's size enters).
    backwards = run(int(10.0 / H), 3000.0, speed=-v)
    assert backwards["brake_temperature"][-1] == rec["brake_temperature"][-1]
    assert backwards["total_pad_wear"][-1] == rec["total_pad_wear"][-1]
    # At standstill there is neither heat nor wear.
    still = run(int(1.0 / H), 3000.0)
    assert np.all(still["brake_temperature"] == p["initial_brake_temperature"])
    assert np.all(still["total_pad_wear"] == 0.0)
    report(
        "braking heat and wear",
        f"10 s at 3 kN, 20 m/s: friction work {work / 1e3:.1f} kJ, +{temperature[-1]:.1f} K "
        f"(documented model {expected:.1f} K), wear {rec['total_pad_wear'][-1] * 1e6:.2f} um",
    )


def test_copper_losses_heat_the_winding(params, report):
    """A 3 s hold at 8 kN (noise-free current sensor): the winding temperature rises by the
    copper losses R(T) i^2, R growing by resistance_temperature per K, over the capacity
    motor_thermal_tau / motor_thermal_resistance, less the cooling to ambient."""
    p = params
    quiet = {"current_noise_std": 0.0, "current_ripple": 0.0, "current_offset_drift": 0.0}
    rec = run(int(3.0 / H), 8000.0, quiet)
    i, temp = rec["motor_current_q"], rec["motor_temperature"]
    resistance = p["resistance"] * (1 + p["resistance_temperature"] * (temp - 20.0))
    capacity = p["motor_thermal_tau"] / p["motor_thermal_resistance"]
    cooling = np.sum((temp - p["ambient_temperature"]) * H) / p["motor_thermal_resistance"]
    expected = (np.sum(resistance * i * i * H) - cooling) / capacity
    rise = temp[-1] - p["ambient_temperature"]
    assert rise == pytest.approx(expected, rel=0.03)
    assert rise > 1.0
    report("winding heating", f"3 s at 8 kN: +{rise:.2f} K (documented model {expected:.2f} K)")


# An exact current sensor (no noise, ripple or offset drift; a 24-bit ADC, LSB 5 uA, in place
# of the 12-bit one's 19.5 mA) without cogging: the measured q current is then the true one,
# which the torque balance J dw/dt = km i - gamma F - T_f ties to the outputs.
EXACT_CURRENT = {
    "current_noise_std": 0.0,
    "current_ripple": 0.0,
    "current_offset_drift": 0.0,
    "current_adc_bits": 24,
    "cogging_amplitude": 0.0,
}


def true_current(rec: dict, p: dict) -> np.ndarray:
    """The q current the torque balance needs without friction (friction_scale = 0) at the
    nominal km: (gamma F + J dw/dt) / km, dw/dt from the speed output."""
    return (p["gamma"] * rec["clamp_force"] + p["inertia"] * np.gradient(rec["motor_speed"], H)) / p["km"]


def test_hot_winding_needs_more_current_for_the_same_force(params, report):
    """Held at 6 kN with the friction off (friction_scale = 0: a stuck rotor's current is
    otherwise anywhere in the stiction band, +-0.7 A, against the 0.3 A effect), exact current
    sensor, once with the winding at 20 C and once at 80 C (the winding starts at
    ambient_temperature; the coefficients are referred to 20 C). The held current is then
    gamma F / km(T), km(T) = km (1 + km_temperature (T - 20 C)): per newton it is larger in the
    hot run by km(T_cold) / km(T_hot), 1.064 for -0.1 %/K over 60 K. Mean over the last second
    of a 2 s hold (the current hunts by about 1 A rms without friction; its mean closes the
    torque balance to 2e-4 of km), so the factor is checked to 0.2 % (3 % of the effect)."""
    p = params
    k0 = int(1.0 / H)
    per_newton, temperature = {}, {}
    for ambient in (20.0, 80.0):
        rec = run(int(2.0 / H), 6000.0, {**EXACT_CURRENT, "friction_scale": 0.0, "ambient_temperature": ambient})
        per_newton[ambient] = rec["motor_current_q"][k0:].mean() / rec["clamp_force"][k0:].mean()
        temperature[ambient] = rec["motor_temperature"][k0:].mean()
    km_at = lambda t: 1 + p["km_temperature"] * (t - 20.0)
    factor = per_newton[80.0] / per_newton[20.0]
    expected = km_at(temperature[20.0]) / km_at(temperature[80.0])
    assert expected > 1.05
    assert factor == pytest.approx(expected, rel=0.002)
    coeff = (1 / factor - 1) / (temperature[80.0] - temperature[20.0])
    report(
        "torque constant vs winding temperature",
        f"6 kN hold at {temperature[20.0]:.1f} C and {temperature[80.0]:.1f} C: current x{factor:.4f} "
        f"(documented x{expected:.4f}), i.e. km {coeff * 100:+.4f} %/K (documented {p['km_temperature'] * 100:+.4f} %/K)",
    )


def test_hot_grease_lowers_the_friction(params, report):
    """Closing a 3 mm air gap (so that ~60 ms run at the capped 995 rad/s, no load) with the
    winding at 20 C and at 80 C, km_temperature = 0 and an exact current sensor: there the
    friction is the grease's alone, Coulomb (the Stribeck dip is gone beyond 50 Stribeck
    speeds) plus viscous, km i = T_c g + B_v g w + J dw/dt, and the grease factor g = 1 +
    grease_temperature (T - 20 C) is 0.82 at 80 C for -0.3 %/K. Measured: the friction torque
    over the documented T_c + B_v w, hot over cold, to 0.5 % (3 % of the 18 % effect)."""
    p = params
    grease, temperature = {}, {}
    for ambient in (20.0, 80.0):
        rec = run(int(0.3 / H), 1000.0, {**EXACT_CURRENT, "km_temperature": 0.0, "air_gap": 3e-3, "ambient_temperature": ambient})
        free = (rec["time"] > 0.1) & (rec["clamp_force"] == 0.0)
        w, n = rec["motor_speed"][free], free.sum()
        assert n > 200 and w.min() > 50 * p["stribeck_speed"] and np.ptp(w) < 2.0
        friction = p["km"] * rec["motor_current_q"][free].mean() - p["inertia"] * (w[-1] - w[0]) / ((n - 1) * H)
        grease[ambient] = friction / (p["coulomb_torque"] + p["viscous_coeff"] * w.mean())
        temperature[ambient] = rec["motor_temperature"][free].mean()
    factor_at = lambda t: 1 + p["grease_temperature"] * (t - 20.0)
    ratio = grease[80.0] / grease[20.0]
    expected = factor_at(temperature[80.0]) / factor_at(temperature[20.0])
    assert expected < 0.85
    assert ratio == pytest.approx(expected, rel=0.005)
    coeff = (ratio - 1) / (temperature[80.0] - temperature[20.0]) * factor_at(temperature[20.0])
    report(
        "grease friction vs winding temperature",
        f"995 rad/s in the gap at {temperature[20.0]:.1f} C and {temperature[80.0]:.1f} C: friction x{ratio:.4f} "
        f"(documented x{expected:.4f}), i.e. {coeff * 100:+.3f} %/K (documented {p['grease_temperature'] * 100:+.3f} %/K)",
    )


def contact_and_stiffness(rec: dict, p: dict, level: float):
    """(first contact angle, incremental stiffness dF/dtheta at `level`) of a slow apply."""
    angle, force = rec["motor_angle"], rec["clamp_force"]
    contact = first_contact_angles(rec)[0]
    near = np.abs(force - level) < 300
    slope = np.polyfit(angle[near], force[near], 1)[0]
    return contact, slope


def slow_apply(k):
    """0 -> 6 kN at 3 kN/s, after 0.2 s released."""
    return min(max(k * H - 0.2, 0.0) * 3000.0, 6000.0)


def curve_slope(p: dict, s: float, force: float) -> float:
    """dF/dtheta of the documented curve scaled by s at the elastic force `force` [N/rad]."""
    delta = np.linspace(0.0, 1e-3, 400_001)
    d = delta[np.searchsorted(s * (p["k1"] + p["k3"] * delta**2) * delta, force)]
    return p["gamma"] * s * (p["k1"] + 3 * p["k3"] * d**2)


def test_hot_and_worn_pads_move_the_contact_point_and_stiffness(params, report):
    """A slow apply with the brake at 300 C: contact earlier by thermal_expansion * 280 K and
    the caliper softer, as the pad compressibility grows by pad_compressibility_temperature
    per K (2x at 300 C); with 6 mm of wear (zeroed at power-up, so the contact stays) the
    caliper is stiffer (the thinner pad). Stiffness measured as dF/dtheta around 3 kN, as a
    ratio to the new, cold brake's, against the ratio of the documented curves."""
    p = params
    n = int(2.4 / H)
    cold = run(n, slow_apply)
    hot = run(n, slow_apply, {"initial_brake_temperature": 300.0})
    worn = run(n, slow_apply, {"pad_wear": 0.006})
    c0, k0 = contact_and_stiffness(cold, p, 3000.0)
    ch, kh = contact_and_stiffness(hot, p, 3000.0)
    cw, kw = contact_and_stiffness(worn, p, 3000.0)
    res = 2 * np.pi / p["encoder_counts"]
    # The node cools during the run: the documented shift at the temperature of the contact.
    t_contact = hot["brake_temperature"][np.flatnonzero(hot["clamp_force"] > 0)[0]]
    shift = p["thermal_expansion"] * (t_contact - 20.0) / p["gamma"]
    assert c0 - ch == pytest.approx(shift, abs=3 * res + 0.02 * shift)
    assert cw == pytest.approx(c0, abs=2 * res)
    share, alpha = p["pad_compliance_share"], p["pad_compressibility_temperature"]
    t_level = hot["brake_temperature"][np.argmin(np.abs(hot["clamp_force"] - 3000.0))]
    soft = 1 / (share * (1 + alpha * (t_level - 20.0)) + 1 - share)
    stiff = 1 / (share * (1 - 0.006 / p["pad_thickness"]) + 1 - share)
    ratio_hot = curve_slope(p, soft, 3000.0) / curve_slope(p, 1.0, 3000.0)
    ratio_worn = curve_slope(p, stiff, 3000.0) / curve_slope(p, 1.0, 3000.0)
    assert kh / k0 == pytest.approx(ratio_hot, rel=0.05)
    assert kw / k0 == pytest.approx(ratio_worn, rel=0.05)
    assert hot["effective_stiffness_scale"][0] == pytest.approx(1 / (share * (1 + alpha * 280.0) + 1 - share))
    report(
        "temperature and wear",
        f"300 C: contact {c0 - ch:.2f} rad earlier (documented {shift:.2f}), stiffness at 3 kN x{kh / k0:.3f} "
        f"(documented x{ratio_hot:.3f}); 6 mm wear: stiffness x{kw / k0:.3f} (documented x{ratio_worn:.3f})",
    )


# ------------------------------------------------------------------------------ contact events


def test_contact_scatter_and_knock_back(params, report):
    """20 applies to 1 kN: at standstill the first-contact angle scatters uniformly by
    +-contact_scatter (std scatter/sqrt(3)); driving with knock_back_probability = 1 every
    apply after the first starts knock_back_gap (0.5-1.5 x) later."""
    p = params
    n = int(20 * 0.6 / H)
    still = first_contact_angles(run(n, applies(20)))
    scatter = p["contact_scatter"] / p["gamma"]
    res = 2 * np.pi / p["encoder_counts"]
    spread = still - p["air_gap"] / p["gamma"]
    assert len(still) == 20
    assert np.all(np.abs(spread) < scatter + 2 * res)
    assert spread.std() == pytest.approx(scatter / np.sqrt(3), rel=0.4)
    knocked = first_contact_angles(run(n, applies(20), {"knock_back_probability": 1.0}, speed=10.0))
    extra = (knocked[1:] - p["air_gap"] / p["gamma"]) * p["gamma"]
    gap = p["knock_back_gap"]
    assert np.all((extra > 0.5 * gap - 1.5 * p["contact_scatter"]) & (extra < 1.5 * gap + 1.5 * p["contact_scatter"]))
    assert extra.mean() == pytest.approx(gap, rel=0.2)
    report(
        "contact scatter and knock-back",
        f"first-contact angle std {spread.std():.3f} rad (documented {scatter / np.sqrt(3):.3f}); "
        f"knock-back mean {extra.mean() * 1e3:.3f} mm (documented {gap * 1e3:.3f} mm)",
    )


# ------------------------------------------------------------------------------ disc thickness variation


def test_disc_thickness_variation_ripples_at_wheel_frequency(params, report):
    """Applied to 3 kN on the force sensor, then the force loop held on a constant external
    feedback (the rotor stands still) while driving at 15 m/s: the clamp force ripples at the
    wheel frequency v / (2 pi r_w) with amplitude dF/dx * disc_thickness_variation / 2."""
    p = params
    v = 15.0
    settle = int(0.6 / H)
    # Without viscoelastic branches and hysteresis the ripple is the elastic curve's alone.
    isolated = {"feedback_source": 1, "maxwell_gain_1": 0.0, "maxwell_gain_2": 0.0, "hysteresis_fraction": 0.0, "hysteresis_constant": 0.0}
    rec = run(
        int(2.0 / H),
        3000.0,
        isolated,
        speed=lambda k: 0.0 if k < settle else v,
        feedback=lambda k, row: row[OUTPUTS.index("clamp_force_sensor") + 1] if k < settle else 3000.0,
    )
    hold = slice(int(1.0 / H), None)
    t, f, angle = rec["time"][hold], rec["clamp_force"][hold], rec["motor_angle"][hold]
    assert np.ptp(angle) < 0.5
    freq = v / (2 * np.pi * p["wheel_radius"])
    basis = np.column_stack([np.sin(2 * np.pi * freq * t), np.cos(2 * np.pi * freq * t), np.ones_like(t), t])
    coef = np.linalg.lstsq(basis, f, rcond=None)[0]
    amplitude = np.hypot(coef[0], coef[1])
    # dF/dx of the documented curve at the mean force (the ripple is small against it).
    stiffness = curve_slope(p, p["stiffness_scale"], f.mean()) / p["gamma"]
    expected = stiffness * p["disc_thickness_variation"] / 2
    assert amplitude == pytest.approx(expected, rel=0.1)
    report(
        "disc thickness variation",
        f"force ripple {amplitude:.0f} N at {freq:.2f} Hz (documented {expected:.0f} N)",
    )


# ------------------------------------------------------------------------------ sensors


def test_force_sensor_lag_and_placement_hysteresis(params, report):
    """On the ramp (4.5 kN/s): without play the sensor trails the exact force by
    force_sensor_tau; without lag it reads force_sensor_hysteresis x F low while applying and
    high while releasing."""
    p = params
    demand = cosim.profile("ramp")[: int(8.0 / H)]
    n = len(demand)
    lag = run(n, lambda k: demand[k], {"force_sensor_hysteresis": 0.0, "force_noise_std": 0.0})
    f, s = lag["clamp_force"], lag["clamp_force_sensor"]
    slope = np.gradient(f, H)
    rising = (slope > 2000.0) & (f > 1000.0) & (lag["time"] > 4.0)
    tau = np.median((f[rising] - s[rising]) / slope[rising])
    assert tau == pytest.approx(p["force_sensor_tau"], rel=0.1)
    play = run(n, lambda k: demand[k], {"force_sensor_tau": 0.0, "force_noise_std": 0.0})
    f, s = play["clamp_force"], play["clamp_force_sensor"]
    slope = np.gradient(f, H)
    moving = (np.abs(slope) > 2000.0) & (f > 1000.0) & (play["time"] > 4.0)
    rel = (s - f)[moving] / f[moving]
    up, down = rel[slope[moving] > 0], rel[slope[moving] < 0]
    h = p["force_sensor_hysteresis"]
    assert np.median(up) == pytest.approx(-h / (1 + h), rel=0.05)
    assert np.median(down) == pytest.approx(h / (1 - h), rel=0.05)
    report(
        "force sensor",
        f"lag {tau * 1e3:.3f} ms (documented {p['force_sensor_tau'] * 1e3:.3f} ms); play {np.median(up) * 100:+.3f} % "
        f"applying, {np.median(down) * 100:+.3f} % releasing (documented +-{h * 100:.2f} %)",
    )


def test_encoder_offset_shifts_every_angle_and_is_tunable(params, report):
    """encoder_offset = 1 rad: the controller releases to encoder 0, so the first contact reads
    1 rad later; set mid-run (fmi2SetReal, tunable) the reading jumps by the change at once."""
    p = params
    base = first_contact_angles(run(int(0.6 / H), applies(1), {"contact_scatter": 0.0}))[0]
    shifted = first_contact_angles(run(int(0.6 / H), applies(1), {"contact_scatter": 0.0, "encoder_offset": 1.0}))[0]
    res = 2 * np.pi / p["encoder_counts"]
    assert shifted - base == pytest.approx(1.0, abs=2 * res)
    k_set = int(0.1 / H)
    rec = run(int(0.12 / H), 0.0, between=lambda k, s: s.set("encoder_offset", 0.5) if k == k_set else None)
    # The reading after the step in which the offset changed.
    jump = rec["motor_angle"][k_set + 1] - rec["motor_angle"][k_set]
    assert jump == pytest.approx(0.5, abs=2 * res)
    report("encoder offset", f"1 rad offset: first contact {shifted - base:.3f} rad later; mid-run +0.5 rad: reading +{jump:.3f} rad")


def test_current_offset_drifts_with_the_winding_temperature(params, report):
    """Held at 8 kN with the friction off and km_temperature = 0, so that the true current is
    the torque balance's (gamma F + J dw/dt) / km; a fast winding node (motor_thermal_tau =
    1 s, not the 30 s default, to heat it by 25-40 K in 2.5 s). The measured current less the
    true one is the sensor offset current_offset_drift (T - T_ambient), 1 mA/K: checked per
    kelvin in two windows (0.5-1 s, 1.5-2.5 s) to 3 %; without the drift the same residual
    is under 0.15 mA (0.5 % of the 26-39 mA)."""
    p = params
    rec = run(
        int(2.5 / H),
        8000.0,
        {**EXACT_CURRENT, "current_offset_drift": p["current_offset_drift"], "friction_scale": 0.0, "km_temperature": 0.0, "motor_thermal_tau": 1.0},
    )
    offset = rec["motor_current_q"] - true_current(rec, p)
    heat = rec["motor_temperature"] - p["ambient_temperature"]
    per_kelvin = []
    for a, b in ((0.5, 1.0), (1.5, 2.5)):
        w = slice(int(a / H), int(b / H))
        assert heat[w].mean() > 20.0
        per_kelvin.append(offset[w].mean() / heat[w].mean())
        assert per_kelvin[-1] == pytest.approx(p["current_offset_drift"], rel=0.03)
    report(
        "current offset drift",
        f"8 kN hold, winding +{heat[int(0.5 / H):int(1.0 / H)].mean():.1f} K and +{heat[int(1.5 / H):].mean():.1f} K: "
        f"offset {per_kelvin[0] * 1e3:.3f} and {per_kelvin[1] * 1e3:.3f} mA/K (documented {p['current_offset_drift'] * 1e3:.3f} mA/K)",
    )


def test_current_ripple_at_the_electrical_frequency(params, report):
    """Closing a 1 mm air gap at a constant 60 rad/s (speed_limit = 60) with the friction off,
    km_temperature = 0 and the sensor otherwise exact: the true current is the torque balance's
    J dw/dt / km (no load), so the measured current less it is the sensor's error, which is
    current_ripple sin(pole_pairs theta), 0.03 A at the electrical angle. Fitted on the encoder
    angle (+ half a count) over the ~47 rad (15 electrical periods) of constant speed: the
    amplitude to 2 % (without ripple the same fit gives under 0.1 mA, 0.3 %), and nothing at
    the mechanical angle (under 5 % of it). The raw current alone would not do: the loops move
    the true current too (the raw reading's fit is ~4 % high here)."""
    p = params
    rec = run(
        int(1.0 / H),
        1000.0,
        {**EXACT_CURRENT, "current_ripple": p["current_ripple"], "friction_scale": 0.0, "km_temperature": 0.0, "speed_limit": 60.0, "air_gap": 1e-3},
    )
    w = rec["motor_speed"]
    free = (rec["time"] > 0.1) & (rec["clamp_force"] == 0.0)
    assert np.all(np.abs(w[free] - 60.0) < 1.0)
    theta = rec["motor_angle"][free] + np.pi / p["encoder_counts"]
    e = p["pole_pairs"] * theta
    basis = np.column_stack([np.sin(e), np.cos(e), np.sin(theta), np.cos(theta), np.ones_like(theta)])
    error = (rec["motor_current_q"] - true_current(rec, p))[free]
    coef = np.linalg.lstsq(basis, error, rcond=None)[0]
    amplitude, mechanical = np.hypot(coef[0], coef[1]), np.hypot(coef[2], coef[3])
    assert amplitude == pytest.approx(p["current_ripple"], rel=0.02)
    assert mechanical < 0.05 * p["current_ripple"]
    report(
        "current ripple",
        f"{p['pole_pairs'] * 60.0 / (2 * np.pi):.1f} Hz electrical at 60 rad/s: {amplitude * 1e3:.2f} mA "
        f"(documented {p['current_ripple'] * 1e3:.2f} mA), at the mechanical angle {mechanical * 1e3:.2f} mA",
    )


# ------------------------------------------------------------------------------ tunables and holds


def test_stiffness_scale_is_tunable_mid_run(params, report):
    """Held at 3 kN on a constant external feedback (rotor still; no viscoelastic branches or
    hysteresis, so the clamp force is the elastic force), stiffness_scale set to 1.2 by
    fmi2SetReal in step mode: the clamp force rises by 20 % within the next step."""
    settle, k_set = int(0.6 / H), int(1.0 / H)
    rec = run(
        int(1.2 / H),
        3000.0,
        {"feedback_source": 1, "maxwell_gain_1": 0.0, "maxwell_gain_2": 0.0, "hysteresis_fraction": 0.0, "hysteresis_constant": 0.0},
        feedback=lambda k, row: row[OUTPUTS.index("clamp_force_sensor") + 1] if k < settle else 3000.0,
        between=lambda k, s: s.set("stiffness_scale", 1.2) if k == k_set else None,
    )
    before, after = rec["clamp_force"][k_set], rec["clamp_force"][k_set + 2]
    assert rec["effective_stiffness_scale"][k_set + 2] == pytest.approx(1.2)
    assert after / before == pytest.approx(1.2, rel=0.005)
    report("tunable stiffness_scale", f"1 -> 1.2 mid-run: clamp force x{after / before:.4f}")


def test_hold_modes(params, report):
    """1.5 s of a hold at 6 kN (from 1 s after the step), noise-free current sensor: the PI loops
    hunt inside the stiction band (the q current wanders by about an ampere rms), the dead band
    stops the rotor and its current stays (a fifth of that), and the ramp-down holds with less
    current on average, within +-hold_band of the demand plus the sensor's lag and play."""
    k0 = int(1.0 / H)
    spans, means = {}, {}
    for mode in (0, 1, 2):
        rec = run(int(2.5 / H), 6000.0, {"hold_mode": mode, "current_noise_std": 0.0, "current_ripple": 0.0})
        i = rec["motor_current_q"][k0:]
        spans[mode], means[mode] = i.std(), i.mean()
        assert np.abs(rec["clamp_force"][k0:] - 6000.0).max() < 2 * params["hold_band"]
    assert spans[0] > 0.5
    assert spans[1] < 0.3 * spans[0]
    assert means[2] < means[0] - 0.3
    report(
        "hold modes",
        "6 kN hold: current std / mean " + ", ".join(f"mode {m}: {spans[m]:.2f} / {means[m]:.2f} A" for m in spans),
    )


# ------------------------------------------------------------------------------ step rule


def test_accumulated_and_multiplied_time_and_variable_steps_agree(params):
    """2 s of the panic profile: a master with t += h gives bit-identical outputs to one with
    t = k*h; 1 s of a 3 kN demand in variable steps (alternating 0.1 and 0.3 ms) reaches the
    0.4 ms grid points bit-identically with 0.2 ms steps."""
    demand = cosim.profile("panic")
    n = int(2.0 / H)
    a = run(n, lambda k: demand[k])
    t, times = 0.0, []
    for _ in range(n):
        times.append((t, H))
        t += H
    b = run(n, lambda k: demand[k], times=times)
    for name in OUTPUTS:
        assert np.array_equal(a[name], b[name]), name
    # Variable steps: 0.1 ms then 0.3 ms, demand from the grid sample of each pair's start.
    steps, t = [], 0.0
    for k in range(n):
        h = 1e-4 if k % 2 == 0 else 3e-4
        steps.append((t, h))
        t += h
    m = n // 2
    fixed = run(m, 3000.0)
    varying = run(m, 3000.0, times=steps[:m])
    # After each pair of variable steps (0.4 ms) both runs are on the same grid point.
    for name in OUTPUTS:
        assert np.array_equal(varying[name][::2], fixed[name][::2]), name


# ------------------------------------------------------------------------------ guide pins


def test_guide_pin_friction_adds_a_constant_part_to_the_hysteresis(params, report):
    """An apply to 1 kN, then the rotor held (the fed-back force set to the demand, so the force
    loop commands zero speed and stiction holds the rotor) for 4 s, five times the slow
    viscoelastic time constant: what remains above the static curve F_e(theta) is the hysteresis
    element's force. With the documented hysteresis_constant h0 against h0 = 0 (nothing else
    changed), the two residuals differ by h0 to within 3 N (one encoder count is about 1.3 N of
    F_e here, the relaxed branches under 1 N)."""
    p = params
    n, k_step, level = int(4.2 / H), int(0.1 / H), 1000.0
    h0 = p["hysteresis_constant"]
    assert h0 > 0

    def held_residual(constant: float) -> float:
        hold = {}

        def feedback(k, row):
            if "k" not in hold and row[5] < level - 300:
                return row[5]
            hold.setdefault("k", k)
            return level

        rec = run(
            n,
            lambda k: level if k >= k_step else 0.0,
            {"feedback_source": 1, "contact_scatter": 0.0, "hysteresis_constant": constant},
            feedback=feedback,
        )
        k0 = hold["k"] + int(0.025 / H)
        assert np.ptp(rec["motor_angle"][k0:]) == 0.0, "the rotor should be held still"
        angle = rec["motor_angle"][-1] + np.pi / p["encoder_counts"]  # mid-count
        # The static curve at the plant's own contact angle and stiffness scale (drift outputs).
        delta = max(p["gamma"] * (angle - rec["contact_angle"][-1]), 0.0)
        elastic = rec["effective_stiffness_scale"][-1] * (p["k1"] + p["k3"] * delta**2) * delta
        return rec["clamp_force"][-1] - elastic

    with_pins, without = held_residual(h0), held_residual(0.0)
    report(
        "guide-pin hysteresis, held at 1 kN",
        f"F - F_e: {with_pins:.2f} N with h0 = {h0:g} N, {without:.2f} N with h0 = 0",
    )
    assert with_pins - without == pytest.approx(h0, abs=3.0)
