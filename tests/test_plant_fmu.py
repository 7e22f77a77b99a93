"""The plant FMU (EmbPlant) through fmpy: its physics on the ramp profile, fixed-position
relaxation, closed-loop tracking, bandwidth against the linearised force loop, seeded noise,
the co-simulation with the estimator (RMSEs against the calibration report) and bit-exact
agreement with the native bench (`virtual-bench record`).

Physical constants are read from the FMU's own modelDescription.xml (start values), so the
checks follow the documented parameters instead of copying them. The measured figures are
printed in the terminal summary ("measured figures")."""

import json
import subprocess

import numpy as np
import pytest

from harness import cosim

H = cosim.H

IDEAL = {
    "contact_scatter": 0.0,
    "force_sensor_tau": 0.0,
    "force_sensor_hysteresis": 0.0,
    "current_ripple": 0.0,
    "current_offset_drift": 0.0,
    "hysteresis_constant": 0.0,
}
"""The drifts and sensor effects that tests/test_plant_effects.py measures, switched off here, so
that each test below measures its own effect alone (the controller, caliper and friction of
the default plant are unchanged)."""

@pytest.fixture(scope="module")
def params(plant_fmu) -> dict:
    """Start values of the plant FMU's parameters, by name (Real and Integer)."""
    md = cosim.read_model_description(str(plant_fmu))
    out = {}
    for v in md.modelVariables:
        if v.causality == "parameter":
            out[v.name] = float(v.start) if v.type == "Real" else int(v.start)
    return out


@pytest.fixture(scope="module")
def ramp(plant_fmu, virtual_bench) -> dict:
    """The `ramp` profile (three 0 -> 9 kN -> 0 triangles, 4.5 kN/s) on the plant alone."""
    return cosim.run_plant(cosim.profile("ramp"), IDEAL)


@pytest.fixture(scope="module")
def ideal_stepwise(plant_fmu, virtual_bench) -> dict:
    """The `stepwise` profile on the plant alone with the effects of IDEAL off."""
    return cosim.run_plant(cosim.profile("stepwise"), IDEAL)


def elastic_force(p: dict, angle):
    """Static caliper curve F_e(theta) of the documented parameters [N]."""
    delta = np.maximum(p["gamma"] * np.asarray(angle) - p["air_gap"], 0.0)
    return p["stiffness_scale"] * (p["k1"] + p["k3"] * delta**2) * delta


def incremental_stiffness(p: dict, force: float) -> float:
    """dF_e/dtheta of the documented curve at the elastic force `force` [N/rad]."""
    delta = np.linspace(0.0, 1e-3, 400_001)
    curve = p["stiffness_scale"] * (p["k1"] + p["k3"] * delta**2) * delta
    d = delta[np.searchsorted(curve, force)]
    return p["gamma"] * p["stiffness_scale"] * (p["k1"] + 3 * p["k3"] * d**2)


def load_friction(p: dict) -> tuple:
    """(apply, release) load-dependent friction [N m/N] of the screw efficiencies
    eta = tan(a)/tan(a + phi), eta' = tan(a - phi)/tan(a)."""
    a, phi = p["lead_angle"], p["friction_angle"]
    eta, eta_back = np.tan(a) / np.tan(a + phi), np.tan(a - phi) / np.tan(a)
    return p["gamma"] * (1 / eta - 1), p["gamma"] * (1 - eta_back)


def ramp_phases(rec: dict):
    """Masks of the apply and release halves of the second and third triangle (the first one
    starts from the released state)."""
    slope = np.gradient(rec["force_demand"])
    late = rec["time"] > 4.0
    return (slope > 0) & late, (slope < 0) & late


# ------------------------------------------------------------------------------ ramp physics


def test_no_force_inside_the_air_gap(ramp, ideal_stepwise, params, report):
    """No force while the encoder angle is short of the contact angle air_gap/gamma; on a
    fully recovered caliper (the first apply of a run) the force appears right at it. A
    contact re-made before the slow viscoelastic branch has recovered (0.8 s) starts a little
    past it: the pad has not yet come back, F = max(F_e + F_1 + F_2 + F_h, 0) stays 0."""
    p = params
    contact = p["air_gap"] / p["gamma"]
    count = 2 * np.pi / p["encoder_counts"]
    lines = []
    for name, rec in (("ramp", ramp), ("stepwise", ideal_stepwise)):
        angle, force = rec["motor_angle"], rec["clamp_force"]
        # The encoder floors the angle: true angle < encoder angle + 1 count.
        inside = angle + count < contact
        assert np.all(force[inside] == 0.0), force[inside].max()
        assert np.all(rec["clamp_force_sensor"][inside] != 0.0)  # the sensor still has its noise
        # Each contact: never before the contact angle; the first one of the run within one
        # sample of gap-closing travel past it.
        touch = np.flatnonzero((force[1:] > 0) & (force[:-1] == 0)) + 1
        first = angle[touch]
        assert len(first) >= 3 and np.all(first >= contact - count), first
        travel = np.abs(rec["motor_speed"][touch[0] - 1]) * H
        assert first[0] < contact + travel + count, (first, travel)
        lines.append(
            f"{name}: F == 0 on all {inside.sum()} samples inside the gap; contact made at "
            f"{', '.join(f'{a:.2f}' for a in first)} rad"
        )
    report(f"air gap (contact angle air_gap/gamma = {contact:.3f} rad)", "\n".join(lines))


def test_force_rises_super_linearly_with_angle(ramp, params, report):
    p = params
    apply, release = ramp_phases(ramp)
    angle, force = ramp["motor_angle"], ramp["clamp_force"]
    lines = []
    slopes = {}
    for lo, hi in ((1000, 2000), (4000, 5000), (7000, 8000)):
        band = apply & (force > lo) & (force < hi)
        slope = np.polyfit(angle[band], force[band], 1)[0]
        documented = incremental_stiffness(p, 0.5 * (lo + hi))
        slopes[lo] = slope
        lines.append(f"dF/dtheta on apply, {lo}-{hi} N: {slope:7.1f} N/rad (documented curve {documented:7.1f})")
        assert slope == pytest.approx(documented, rel=0.10), (lo, hi)
    ratio = slopes[7000] / slopes[1000]
    documented_ratio = incremental_stiffness(p, 7500) / incremental_stiffness(p, 1500)
    assert ratio > 2.5
    assert ratio == pytest.approx(documented_ratio, rel=0.15)
    # Apply runs above the static curve (viscoelastic branches + hysteresis), release below.
    elastic = elastic_force(p, angle + np.pi / p["encoder_counts"])  # mid-count angle
    loaded = force > 1000
    up = np.median(force[apply & loaded] / elastic[apply & loaded])
    down = np.median(force[release & loaded] / elastic[release & loaded])
    assert 1.0 + 0.8 * p["hysteresis_fraction"] < up < 1.10
    assert 0.90 < down < 1.0 - 0.8 * p["hysteresis_fraction"]
    lines.append(f"stiffness ratio 7.5 kN / 1.5 kN: {ratio:.2f} (documented curve {documented_ratio:.2f})")
    lines.append(f"median F / F_e(theta): apply {up:.3f}, release {down:.3f} (hysteresis bound {p['hysteresis_fraction']})")
    report("caliper stiffness (ramp)", "\n".join(lines))


def test_apply_and_release_current_differ_by_the_friction_band(ramp, params, report):
    """At the same exact force the load torque gamma*F is the same, so the mean q-current of
    the apply and release passes differs by the friction band: Eq. (7) at the pass speeds
    plus the load-dependent terms, 2*Tc + (Ts - Tc)(exp(-|w_a|/w_s) + exp(-|w_r|/w_s))
    + (c_apply + c_release)*F + Bv(|w_a| + |w_r|), divided by km, with the screw's load
    friction c_apply = gamma (1/eta - 1), c_release = gamma (1 - eta') (noise and offset
    cancel). The band seen at the 0.2 ms samples is 0-5 % short of it, most at low force: the
    ramp's demand is a staircase of 0.9 N per sample, and the current ripple that each stair
    causes is seen at the same phase on every sample, with opposite signs for apply and
    release (inside the plant the friction torque equals Eq. (7) at the instantaneous speed)."""
    p = params
    s = p["friction_scale"]
    apply, release = ramp_phases(ramp)
    force, current, speed = ramp["clamp_force"], ramp["motor_current_q"], ramp["motor_speed"]
    def stribeck(w):
        return p["coulomb_torque"] + (p["stiction_torque"] - p["coulomb_torque"]) * np.exp(-w / p["stribeck_speed"])

    lines = [f"{'F [N]':>6} {'i_apply':>8} {'i_release':>9} {'band [A]':>9} {'Eq. (7)':>8} {'w_a, w_r [rad/s]':>17} {'band [mN m]':>11}"]
    for level in range(1000, 9000, 1000):
        near = np.abs(force - level) < 100
        a, r = apply & near, release & near
        assert a.sum() > 300 and r.sum() > 300
        band = current[a].mean() - current[r].mean()
        wa, wr = speed[a].mean(), -speed[r].mean()
        assert wa > 0 and wr > 0
        torque = s * (
            stribeck(wa) + stribeck(wr) + sum(load_friction(p)) * level
            + p["viscous_coeff"] * (wa + wr)
        )
        documented = torque / p["km"]
        lines.append(
            f"{level:6d} {current[a].mean():8.3f} {current[r].mean():9.3f} {band:9.3f} {documented:8.3f} "
            f"{wa:8.2f}, {wr:6.2f} {band * p['km'] * 1e3:11.1f}"
        )
        assert documented * 0.94 < band < documented * 1.01, level
    # At the same angle the difference is larger still: the apply pass also carries more force
    # (viscoelasticity and hysteresis).
    angle = ramp["motor_angle"]
    for theta in (25.0, 28.0, 31.0):
        near = np.abs(angle - theta) < 0.05
        a, r = apply & near, release & near
        assert force[a].mean() > force[r].mean()
        assert current[a].mean() - current[r].mean() > 1.0
        lines.append(
            f"at theta = {theta} rad: F {force[a].mean():.0f} / {force[r].mean():.0f} N, "
            f"i {current[a].mean():.2f} / {current[r].mean():.2f} A (apply / release)"
        )
    report("friction band (ramp, same exact force)", "\n".join(lines))


# ------------------------------------------------------------------------------ relaxation


def fit_two_exponentials(t, y):
    """Least-squares y = c0 + c1 exp(-t/tau1) + c2 exp(-t/tau2) (variable projection on a
    refined grid of tau1 < tau2): (tau1, tau2, c, rms residual)."""

    def solve(tau1, tau2):
        a = np.column_stack([np.ones_like(t), np.exp(-t / tau1), np.exp(-t / tau2)])
        c = np.linalg.lstsq(a, y, rcond=None)[0]
        return float(np.sum((a @ c - y) ** 2)), c

    grid1, grid2 = np.geomspace(0.005, 0.3, 40), np.geomspace(0.3, 5.0, 40)
    best = min(((*solve(a, b), a, b) for a in grid1 for b in grid2), key=lambda x: x[0])
    sse, c, tau1, tau2 = best
    for width in (0.08, 0.02, 0.005, 0.001):
        for a in tau1 * np.linspace(1 - width, 1 + width, 9):
            for b in tau2 * np.linspace(1 - width, 1 + width, 9):
                s, cc = solve(a, b)
                if s < sse:
                    sse, c, tau1, tau2 = s, cc, a, b
    return tau1, tau2, c, np.sqrt(sse / len(t))


def test_force_relaxes_with_the_viscoelastic_time_constants(plant_fmu, params, report):
    """A fast apply to 5 kN, then the rotor held: sensorless mode (feedback_source = 1) with the
    fed-back force equal to the demand, so the force loop commands zero speed and Karnopp
    stiction holds the rotor. At a fixed angle the force decays as two exponentials with the
    Maxwell time constants."""
    p = params
    n, k_step, level = int(4.2 / H), int(0.1 / H), 5000.0
    demand = np.zeros(n)
    demand[k_step:] = level
    hold = {}

    def feedback(k, row):
        # The force sensor closes the loop until 300 N below the demand (the force integrator
        # never integrates that far from the demand), then the demand itself (zero error).
        if "k" not in hold and row[6] < level - 300:
            return row[6]
        hold.setdefault("k", k)
        return level

    rec = cosim.run_plant(demand, {"feedback_source": 1}, force_feedback=feedback)
    k0 = hold["k"] + int(0.025 / H)  # the rotor has come to rest
    angle = rec["motor_angle"][k0:]
    assert np.ptp(angle) == 0.0, "the rotor should be held still"
    assert np.all(rec["motor_speed"][k0:] == 0.0)
    t = rec["time"][k0::5] - rec["time"][k0]
    force = rec["clamp_force"][k0::5]
    tau1, tau2, c, rms = fit_two_exponentials(t, force)
    assert tau1 == pytest.approx(p["maxwell_tau_1"], rel=0.03)
    assert tau2 == pytest.approx(p["maxwell_tau_2"], rel=0.03)
    assert rms < 1.0
    # The branch amplitudes are at most g_i times the elastic force (the fast branch already
    # relaxed a little during the apply), and what remains is F_e plus the hysteresis force.
    elastic = elastic_force(p, angle[0] + np.pi / p["encoder_counts"])
    assert 0 < c[1] < p["maxwell_gain_1"] * elastic and 0 < c[2] < p["maxwell_gain_2"] * elastic
    assert c[0] == pytest.approx(elastic * (1 + p["hysteresis_fraction"]), rel=0.01)
    report(
        "viscoelastic relaxation (rotor held at %.3f rad)" % angle[0],
        f"F(t) = {c[0]:.1f} + {c[1]:.1f} exp(-t/{tau1 * 1e3:.2f} ms) + {c[2]:.1f} exp(-t/{tau2 * 1e3:.1f} ms) N, "
        f"rms residual {rms:.3f} N\n"
        f"documented tau = {p['maxwell_tau_1'] * 1e3:.0f} ms, {p['maxwell_tau_2'] * 1e3:.0f} ms; "
        f"static F_e(theta) = {elastic:.1f} N",
    )


# ------------------------------------------------------------------------------ control


def test_stepwise_run_tracks_the_demand(ideal_stepwise, report):
    """Every step of the stepwise run: settling into +-2 % of the step (at least +-20 N),
    10-90 % rise, overshoot, and the error over the second half of each hold."""
    stepwise = ideal_stepwise
    t, demand, force = stepwise["time"], stepwise["force_demand"], stepwise["clamp_force"]
    changes = np.flatnonzero(np.diff(demand) != 0) + 1
    ends = [*changes[1:], len(t)]
    kinds = {"from released": [], "in contact": [], "release": []}
    overshoots, hold_errors = [], []
    for k, end in zip(changes, ends):
        before, after = demand[k - 1], demand[k]
        step = after - before
        error = force[k:end] - after
        outside = np.flatnonzero(np.abs(error) > max(0.02 * abs(step), 20.0))
        settle = (outside[-1] + 1) * H if outside.size else 0.0
        progress = (force[k:end] - before) / step
        rise = (np.argmax(progress >= 0.9) - np.argmax(progress >= 0.1)) * H
        overshoot = max(0.0, (error.max() if step > 0 else -error.min()) / abs(step))
        kind = "release" if after == 0 else "from released" if before == 0 else "in contact"
        kinds[kind].append((settle, rise))
        overshoots.append(overshoot)
        hold_errors.append(error[len(error) // 2 :])
    held = np.concatenate(hold_errors)
    bounds = {"from released": 0.060, "in contact": 0.040, "release": 0.025}
    lines = []
    for kind, figures in kinds.items():
        settle = np.array([s for s, _ in figures])
        rise = np.array([r for _, r in figures])
        assert len(figures) >= 3, kind
        assert settle.max() < bounds[kind], (kind, settle)
        lines.append(
            f"{kind:>14} ({len(figures):2d} steps): settling (2 %) {settle.min() * 1e3:5.1f}-{settle.max() * 1e3:5.1f} ms, "
            f"10-90 % rise {rise.min() * 1e3:4.1f}-{rise.max() * 1e3:4.1f} ms"
        )
    assert max(overshoots) < 0.05
    assert np.abs(held.mean()) < 1.0 and np.abs(held).max() < 10.0
    lines.append(f"overshoot max {max(overshoots) * 100:.2f} % of the step")
    lines.append(f"hold error (second half of each hold): mean {held.mean():+.2f} N, max |e| {np.abs(held).max():.2f} N")
    report("force tracking (stepwise)", "\n".join(lines))


SINE_AMPLITUDE = 250.0
"""Small-signal test amplitude [N] (the documented +-250 N sines)."""


def sine_response(level: float, frequencies, segment: float = 0.3, lead: float = 0.5) -> dict:
    """Gain [dB] and phase [deg] of clamp force over demand at each frequency: the plant held at
    `level`, then +-SINE_AMPLITUDE sines of `segment` seconds each (the first 0.1 s of each
    dropped), each fitted by least squares."""
    t = np.arange(int((lead + segment * len(frequencies)) / H)) * H
    demand = np.where(t >= 0.05, level, 0.0)
    for j, f in enumerate(frequencies):
        m = (t >= lead + j * segment) & (t < lead + (j + 1) * segment)
        demand[m] += SINE_AMPLITUDE * np.sin(2 * np.pi * f * (t[m] - lead - j * segment))
    force = cosim.run_plant(demand, IDEAL)["clamp_force"]
    out = {}
    for j, f in enumerate(frequencies):
        m = (t >= lead + j * segment + 0.1) & (t < lead + (j + 1) * segment)
        a = np.column_stack([np.sin(2 * np.pi * f * t[m]), np.cos(2 * np.pi * f * t[m]), np.ones(m.sum())])
        cd, cf = (np.linalg.lstsq(a, y[m], rcond=None)[0] for y in (demand, force))
        g = complex(cf[0], cf[1]) / complex(cd[0], cd[1])
        out[f] = (20 * np.log10(abs(g)), np.degrees(np.angle(g)))
    return out


def small_signal_bandwidth(level: float, frequencies=(10, 20, 30, 40, 50, 60, 70, 80, 90)):
    """-3 dB frequency of the force loop around `level`, interpolated between sine tests."""
    response = sine_response(level, frequencies)
    db = np.array([response[f][0] for f in frequencies])
    j = int(np.argmax(db < -3.0))
    assert j > 0, "the -3 dB point is not bracketed"
    f3 = np.interp(-3.0, [db[j], db[j - 1]], [frequencies[j], frequencies[j - 1]])
    return float(f3), response


def compression(p: dict, force: float, scale: float) -> float:
    """Compression d [m] of the caliper curve scale*(k1 d + k3 d^3) = force (Newton)."""
    d = 0.0
    for _ in range(100):
        d = max(d - (scale * (p["k1"] * d + p["k3"] * d**3) - force) / (scale * (p["k1"] + 3 * p["k3"] * d * d)), 0.0)
    return d


def hysteresis_element_sticks(p: dict, level: float) -> bool:
    """Whether the elasto-plastic element stays stuck over the +-SINE_AMPLITUDE sine: the pad
    travel (peak to peak, with the element as a parallel spring) is less than the travel
    2*(constant + fraction*F_e)/k_h over which it changes sides."""
    sc = p["stiffness_scale"]
    d = compression(p, level, sc)
    k_total = sc * (p["k1"] + 3 * p["k3"] * d * d + p["hysteresis_stiffness"])
    bound = p["hysteresis_constant"] + p["hysteresis_fraction"] * level
    return 2 * SINE_AMPLITUDE / k_total < 2 * bound / (sc * p["hysteresis_stiffness"])


def linearised_closed_loop(p: dict, level: float, f) -> np.ndarray:
    """F/F_demand of the cascade (plant/src/controller.rs) linearised around `level`, from the
    FMU's parameters alone: scheduled force PI -> speed PI -> current loop (first order at
    current_bandwidth: pole-zero cancellation, back-EMF fed forward) -> rotor J, viscous
    friction and load torque gamma*F, the speed fed back through the encoder's critically
    damped tracking observer -> caliper: incremental stiffness with the two Maxwell
    branches g_i s tau_i/(1 + s tau_i), plus the hysteresis element as a parallel spring
    k_h if it sticks (else it adds nothing). Coulomb, Stribeck and load friction are left
    out (not linearisable at the speed reversals of a sine)."""
    s = 2j * np.pi * np.asarray(f, dtype=float)
    g, sc = p["gamma"], p["stiffness_scale"]
    d = compression(p, level, sc)
    elastic = g * sc * (p["k1"] + 3 * p["k3"] * d * d)  # [N/rad]
    visco = sum(p[f"maxwell_gain_{i}"] * s * p[f"maxwell_tau_{i}"] / (1 + s * p[f"maxwell_tau_{i}"]) for i in (1, 2))
    stiffness = elastic * (1 + visco) + (g * sc * p["hysteresis_stiffness"] if hysteresis_element_sticks(p, level) else 0.0)
    nominal = [p["k1"] + 3 * p["k3"] * compression(p, x, 1.0) ** 2 for x in (p["force_gain_reference"], level)]
    schedule = np.clip(nominal[0] / nominal[1], 0.1, 10.0)
    force_pi = schedule * (p["force_kp"] + p["force_ki"] / s)
    speed_pi = p["speed_kp"] + p["speed_ki"] / s
    current_loop = p["current_bandwidth"] / (s + p["current_bandwidth"])
    rotor = 1 / (p["inertia"] * s + p["friction_scale"] * p["viscous_coeff"] + g * stiffness / s)  # omega/torque
    w = p["speed_observer_bandwidth"]
    observer = (2 * w * s + w * w) / (s * s + 2 * w * s + w * w)  # observed/true speed
    speed_loop = p["km"] * speed_pi * current_loop * rotor
    force_loop = force_pi * speed_loop / (1 + speed_loop * observer) * stiffness / s
    return force_loop / (1 + force_loop)


def linearised_bandwidth(p: dict, level: float) -> float:
    f = np.linspace(1.0, 300.0, 29_901)
    db = 20 * np.log10(np.abs(linearised_closed_loop(p, level, f)))
    return float(f[np.argmax(db < -3.0)])


@pytest.mark.parametrize("level", [1000.0, 5000.0, 8000.0])
def test_small_signal_bandwidth_is_the_linearised_loops(plant_fmu, params, level, report):
    """The -3 dB frequency measured with +-250 N sines against the linearised force loop.
    Measured at 1, 5, 8 kN: 29.0, 46.2, 39.8 Hz; linearised 34.9, 56.6, 49.0 Hz (the element
    slips at 1 kN, sticks at 5 and 8 kN). The Coulomb friction the linear model leaves out
    and the encoder quantisation seen through the speed observer cost 15-20 %, never add. Definition check: a sine at the reported frequency itself
    has -3 dB gain."""
    f3, response = small_signal_bandwidth(level)
    linear = linearised_bandwidth(params, level)
    assert 0.8 * linear < f3 < linear, (f3, linear)
    at_f3 = sine_response(level, (f3,))[f3][0]
    assert at_f3 == pytest.approx(-3.0, abs=0.3), at_f3
    text = ", ".join(f"{f} Hz {db:+.1f} dB/{ph:.0f} deg" for f, (db, ph) in response.items())
    report(
        f"bandwidth around {level:.0f} N",
        f"-3 dB at {f3:.1f} Hz (linearised loop {linear:.1f} Hz, ratio {f3 / linear:.3f}; gain measured at it {at_f3:+.2f} dB)\n{text}",
    )


# ------------------------------------------------------------------------------ noise


def test_same_seed_identical_other_seed_differs(plant_fmu, params, report):
    demand = cosim.profile("panic")[: int(1.5 / H)]
    a = cosim.run_plant(demand, IDEAL)
    b = cosim.run_plant(demand, {**IDEAL, "noise_seed": params["noise_seed"]})
    c = cosim.run_plant(demand, {**IDEAL, "noise_seed": params["noise_seed"] + 1})
    for name in cosim.PLANT_COLUMNS:
        assert np.array_equal(bits(a[name]), bits(b[name])), name
    for name in ("motor_current_q", "clamp_force_sensor", "clamp_force"):
        assert not np.array_equal(a[name], c[name]), name
    # The force sensor's noise has its documented level; the other seed changes the run only
    # by what the noise does through the loop.
    noise = a["clamp_force_sensor"] - a["clamp_force"]
    assert noise.std() == pytest.approx(params["force_noise_std"], rel=0.05)
    loaded = demand > 0
    diff = np.abs(a["clamp_force"] - c["clamp_force"])[loaded]
    # Measured: 5.7 N for seeds 1 vs 2 (the speed loop on the encoder observer); documented 5.7 N.
    assert 0.5 < diff.max() < 8.0, diff.max()
    report(
        "noise",
        f"force-sensor noise std {noise.std():.2f} N (documented {params['force_noise_std']}); "
        f"seed {params['noise_seed']} vs {params['noise_seed'] + 1}: exact force differs by up to {diff.max():.1f} N",
    )


# ------------------------------------------------------------------------------ co-simulation


def bits(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


REPORT = cosim.FMU_DIR / "report" / "report.json"


def test_stepwise_cosimulation_rmse_is_the_calibration_reports(stepwise, report):
    """The three RMSEs of the fmpy co-simulation (baked estimator) against the independent
    offline evaluation of `emb-calibrate all` in report.json (row `bench:stepwise`): equal to
    1e-9 relative; the fused estimate beats both models."""
    assert len(stepwise["time"]) == 160_000
    if not REPORT.exists():
        pytest.fail(f"{REPORT} is missing: run ./build-fmu", pytrace=False)
    row = next(r for r in json.loads(REPORT.read_text())["rows"] if r["recording"] == "bench:stepwise")
    errors = cosim.rmse(stepwise)
    fields = {"clamp_force_estimate": "tuned", "clamp_force_stiffness": "stiffness", "clamp_force_torque": "torque_balance"}
    for name, field in fields.items():
        assert errors[name] == pytest.approx(row[field], rel=1e-9, abs=0.0), (name, errors[name], row[field])
    fused, stiffness, torque = (errors[n] for n in fields)
    # Measured 125.48 < 138.22 < 712.35 (untuned filter, report only) < 1465.79 N.
    assert fused < stiffness < row["untuned"] < torque, (errors, row["untuned"])
    report("stepwise co-simulation, baked estimator (= report.json)", cosim.rmse_table(stepwise))


def native_record(virtual_bench, profile: str, out, set_plant=()):
    # The estimator FMU holds the calibrated parameters; the native bench is given the same file.
    args = [virtual_bench, "record", profile, "--params", cosim.PARAMS, "--out", out]
    for item in set_plant:
        args += ["--set-plant", item]
    run = subprocess.run(args, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return cosim.read_csv(out)


def assert_same_bits(fmpy: dict, native: dict):
    assert list(native) == list(cosim.COLUMNS)
    for name in cosim.COLUMNS:
        mismatch = np.flatnonzero(bits(fmpy[name]) != bits(native[name]))
        assert mismatch.size == 0, f"{name}: first mismatch at sample {mismatch[0]}"


def test_fmpy_and_native_stepwise_runs_agree_bit_for_bit(stepwise, virtual_bench, tmp_path):
    assert_same_bits(stepwise, native_record(virtual_bench, "stepwise", tmp_path / "native.csv"))


def test_fmpy_and_native_agree_with_plant_parameters_set(virtual_bench, estimator_fmu, plant_fmu, tmp_path):
    settings = ("noise_seed=7", "friction_scale=1.3", "air_gap=0.00035", "stiffness_scale=0.9", "current_offset=-0.05")
    fmpy = cosim.run_profile("panic", cosim.parse_assignments(settings))
    assert_same_bits(fmpy, native_record(virtual_bench, "panic", tmp_path / "native.csv", settings))
    default = native_record(virtual_bench, "panic", tmp_path / "default.csv")
    assert not np.array_equal(default["clamp_force"], fmpy["clamp_force"])
    run = subprocess.run([virtual_bench, "record", "panic", "--out", tmp_path / "x.csv", "--set-plant", "no_such=1"], capture_output=True, text=True)
    assert run.returncode != 0 and "no parameter 'no_such'" in run.stderr
