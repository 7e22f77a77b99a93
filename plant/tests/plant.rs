//! Closed-loop behaviour of the plant through its public API.

use plant::profiles::SAMPLE_INTERVAL;
use plant::{Inputs, Mode, Outputs, Plant, PlantParams, Profile};

fn demand(force_demand: f64) -> Inputs {
    Inputs {
        force_demand,
        ..Inputs::default()
    }
}

fn bits(o: &Outputs) -> [u64; 5] {
    [
        o.motor_angle.to_bits(),
        o.motor_current_q.to_bits(),
        o.motor_speed.to_bits(),
        o.clamp_force.to_bits(),
        o.clamp_force_sensor.to_bits(),
    ]
}

/// Run `profile` from t = 0 to `t_end` at the bench sampling, calling `f` after each sample.
fn run_profile(plant: &mut Plant, profile: Profile, t_end: f64, mut f: impl FnMut(f64, &Plant)) {
    let n = (t_end / SAMPLE_INTERVAL).round() as usize;
    for k in 1..=n {
        let t = k as f64 * SAMPLE_INTERVAL;
        plant.advance(t, &demand(profile.demand(t)));
        f(t, plant);
    }
}

#[test]
fn no_force_inside_the_air_gap() {
    let params = PlantParams::default();
    let theta_c = params.contact_angle();
    assert!((theta_c - 0.3e-3 / 1.889e-5).abs() < 1e-9);
    assert_eq!(params.elastic_force(theta_c), 0.0);
    assert_eq!(params.elastic_force(-3.0), 0.0);
    let mut plant = Plant::new(params);
    let mut contact_seen = false;
    run_profile(&mut plant, Profile::Ramp, 4.0, |t, p| {
        let x = p.internals();
        let f = p.outputs().clamp_force;
        if x.motor_angle <= theta_c {
            assert_eq!(
                f, 0.0,
                "force {f} N at theta {} < theta_c, t = {t}",
                x.motor_angle
            );
        } else if f > 0.0 {
            contact_seen = true;
        }
    });
    assert!(contact_seen);
}

#[test]
fn force_rises_super_linearly_past_contact() {
    let params = PlantParams::default();
    let theta_c = params.contact_angle();
    let mut plant = Plant::new(params);
    // (angle past contact, clamp force) on the first slow apply of the ramp profile.
    let mut samples = Vec::new();
    run_profile(&mut plant, Profile::Ramp, 2.0, |_, p| {
        samples.push((p.internals().motor_angle - theta_c, p.outputs().clamp_force));
    });
    let force_at = |angle: f64| {
        samples
            .iter()
            .min_by(|a, b| (a.0 - angle).abs().total_cmp(&(b.0 - angle).abs()))
            .map(|s| s.1)
            .unwrap_or(0.0)
    };
    let (f5, f10, f15) = (force_at(5.0), force_at(10.0), force_at(15.0));
    // A linear spring would give ratios 2 and 3; the cubic caliper gives about 3 and 6.8.
    assert!(f5 > 500.0, "F(5 rad) = {f5}");
    assert!(f10 / f5 > 2.5, "F(10)/F(5) = {}", f10 / f5);
    assert!(f15 / f5 > 5.5, "F(15)/F(5) = {}", f15 / f5);
    // Increasing incremental stiffness.
    assert!(f15 - f10 > 1.5 * (f10 - f5));
}

#[test]
fn apply_torque_exceeds_release_torque_by_the_friction_band() {
    let params = PlantParams::default();
    let level = 5000.0;
    let theta_level = (0..400_000)
        .map(|k| params.contact_angle() + k as f64 * 1e-4)
        .find(|&th| params.elastic_force(th) >= level)
        .unwrap_or(0.0);
    let mut plant = Plant::new(params.clone());
    // [apply, release]: sums of km*iq, clamp force and speed within +-0.3 rad of theta_level.
    let mut acc = [[0.0; 3]; 2];
    let mut count = [0usize; 2];
    let profile = Profile::Ramp;
    run_profile(&mut plant, profile, 8.0, |t, p| {
        let x = p.internals();
        if (x.motor_angle - theta_level).abs() < 0.3 {
            let i = usize::from(profile.demand(t + 0.01) < profile.demand(t));
            acc[i][0] += x.motor_torque;
            acc[i][1] += p.outputs().clamp_force;
            acc[i][2] += x.motor_speed.abs();
            count[i] += 1;
        }
    });
    assert!(count.iter().all(|&n| n > 200), "{count:?}");
    let mean = |i: usize, j: usize| acc[i][j] / count[i] as f64;
    let (t_apply, f_apply, w_apply) = (mean(0, 0), mean(0, 1), mean(0, 2));
    let (t_release, f_release, w_release) = (mean(1, 0), mean(1, 1), mean(1, 2));
    let band = t_apply - t_release;
    assert!((0.04..0.075).contains(&band), "band {band} N m");
    // The torque balance: load torque difference (viscoelastic/hysteretic force difference at
    // equal angle) plus the friction of both directions.
    let friction_band = band - params.gamma * (f_apply - f_release);
    let (c_apply, c_release) = params.load_friction();
    let load_terms = c_apply * f_apply + c_release * f_release;
    let viscous = params.viscous_coeff * (w_apply + w_release);
    let low = 2.0 * params.coulomb_torque + load_terms + viscous;
    let high = 2.0 * params.stiction_torque + load_terms + viscous;
    assert!(
        (0.9 * low..1.1 * high).contains(&friction_band),
        "friction band {friction_band} not in [{low}, {high}]"
    );
    assert!(
        f_apply > f_release,
        "apply force {f_apply} <= release {f_release}"
    );
}

#[test]
fn step_to_5kn_is_tracked() {
    let level = 5000.0;
    let mut plant = Plant::new(PlantParams::default());
    let (mut t10, mut t90, mut peak) = (f64::NAN, f64::NAN, 0.0_f64);
    let (mut err, mut n) = (0.0, 0);
    for k in 1..=5000 {
        let t = k as f64 * SAMPLE_INTERVAL;
        plant.advance(t, &demand(level));
        let f = plant.outputs().clamp_force;
        if t10.is_nan() && f >= 0.1 * level {
            t10 = t;
        }
        if t90.is_nan() && f >= 0.9 * level {
            t90 = t;
        }
        peak = peak.max(f);
        if t > 0.7 {
            err += level - f;
            n += 1;
        }
    }
    let rise = t90 - t10;
    // Documented: 12.6 ms rise, 90 % after 34 ms.
    assert!(rise <= 0.015, "10-90 % rise time {rise} s");
    assert!(t90 <= 0.04, "90 % reached at {t90} s");
    assert!(peak <= 1.01 * level, "overshoot to {peak} N");
    // The loop holds the sensor reading; the exact force is off by at most the sensor's play.
    let mean_error = err / n as f64;
    let play = PlantParams::default().force_sensor_hysteresis * level;
    assert!(
        mean_error.abs() < 5.0 + play,
        "steady-state error {mean_error} N"
    );
    assert_eq!(plant.internals().mode, Mode::Force);
}

#[test]
fn stepwise_run_is_tracked() {
    let params = PlantParams::default();
    let profile = Profile::Stepwise;
    assert_eq!(profile.duration(), 32.0);
    assert_eq!(profile.sample_count(), 160_000);
    let mut plant = Plant::new(params);
    let (mut max_force, mut sq, mut n, mut settled_err) = (0.0_f64, 0.0, 0usize, 0.0_f64);
    run_profile(&mut plant, profile, profile.duration(), |t, p| {
        let d = profile.demand(t);
        let f = p.outputs().clamp_force;
        max_force = max_force.max(f);
        sq += (d - f) * (d - f);
        n += 1;
        // 0.3 s after any demand change the force is within 2 % (+ 30 N) of the demand.
        if profile.demand(t - 0.3) == d && d > 0.0 {
            settled_err = settled_err.max((d - f).abs() - 0.02 * d);
        }
    });
    assert_eq!(n, 160_000);
    assert!((plant.time() - 32.0).abs() < 1e-9);
    assert!(
        (8_500.0..9_200.0).contains(&max_force),
        "max force {max_force}"
    );
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 600.0, "rms tracking error {rms} N");
    assert!(settled_err < 30.0, "settled error {settled_err} N");
}

#[test]
fn same_seed_same_outputs_different_seed_different() {
    let run = |seed: u64| {
        let params = PlantParams {
            noise_seed: seed,
            ..PlantParams::default()
        };
        let mut plant = Plant::new(params);
        let mut out = Vec::new();
        run_profile(&mut plant, Profile::Panic, 0.7, |_, p| {
            out.push(bits(&p.outputs()))
        });
        out
    };
    let a = run(7);
    assert_eq!(a, run(7));
    let b = run(8);
    assert_ne!(a, b);
    // Different noise changes the measured signals at almost every sample.
    let differing = a.iter().zip(&b).filter(|(x, y)| x[4] != y[4]).count();
    assert!(differing > a.len() * 9 / 10);
}

#[test]
fn results_do_not_depend_on_how_time_is_split() {
    let chunked = |h: f64| {
        let mut plant = Plant::new(PlantParams::default());
        let mut out = Vec::new();
        let mut k = 0u64;
        while (k as f64) * h < 0.3 - 1e-12 {
            k += 1;
            let t = k as f64 * h;
            // Demand changes only on the 2e-4 s grid, the same for every split.
            let d = Profile::Panic.demand(0.5 + (t / 2e-4 - 1e-6).floor() * 2e-4);
            plant.advance(t, &demand(d));
            if ((t / 2e-4).round() * 2e-4 - t).abs() < 1e-12 {
                out.push((plant.time().to_bits(), bits(&plant.outputs())));
            }
        }
        out
    };
    let a = chunked(1e-4);
    let b = chunked(2e-4);
    assert_eq!(a.len(), 1500);
    assert_eq!(a, b);
    // One call for 2e-4 s is exactly 20 steps of 1e-5 s.
    let mut plant = Plant::new(PlantParams::default());
    plant.advance(0.0002, &demand(1000.0));
    assert_eq!(plant.time(), 20.0 * 1e-5);
    // Times between grid points advance only whole steps.
    plant.advance(0.000_215, &demand(1000.0));
    assert_eq!(plant.time(), 21.0 * 1e-5);
    plant.advance(0.0001, &demand(1000.0));
    assert_eq!(plant.time(), 21.0 * 1e-5);
    // Irregular splits reach exactly the state of one call.
    let mut whole = Plant::new(PlantParams::default());
    whole.advance(0.1, &demand(3000.0));
    let mut pieces = Plant::new(PlantParams::default());
    let mut t = 0.0_f64;
    while t < 0.1 {
        t = (t + 3.7e-5).min(0.1);
        pieces.advance(t, &demand(3000.0));
    }
    assert_eq!(pieces, whole);
}

#[test]
fn serde_round_trip_continues_bit_identically() {
    let mut plant = Plant::new(PlantParams::default());
    run_profile(&mut plant, Profile::Stepwise, 1.3, |_, _| {});
    let json = serde_json::to_string(&plant).expect("serialize");
    let mut restored: Plant = serde_json::from_str(&json).expect("deserialize");
    assert_eq!(restored, plant);
    for k in 1..=2000 {
        let t = 1.3 + k as f64 * SAMPLE_INTERVAL;
        let inputs = demand(Profile::Stepwise.demand(t));
        plant.advance(t, &inputs);
        restored.advance(t, &inputs);
        assert_eq!(bits(&plant.outputs()), bits(&restored.outputs()));
    }
    assert_eq!(restored, plant);
    // The compact binary format of state snapshots round-trips as well.
    let blob = postcard::to_stdvec(&plant).expect("serialize");
    let mut restored: Plant = postcard::from_bytes(&blob).expect("deserialize");
    assert_eq!(restored, plant);
    plant.advance(1.8, &demand(2000.0));
    restored.advance(1.8, &demand(2000.0));
    assert_eq!(restored, plant);
}

#[test]
fn external_feedback_closes_the_force_loop() {
    let mut plant = Plant::new(PlantParams::default());
    let bias = 500.0;
    for k in 1..=5000 {
        let t = k as f64 * SAMPLE_INTERVAL;
        let estimate = plant.outputs().clamp_force + bias;
        let inputs = Inputs {
            force_demand: 4000.0,
            force_feedback: estimate,
            use_external_feedback: true,
            ..Inputs::default()
        };
        plant.advance(t, &inputs);
    }
    let f = plant.outputs().clamp_force;
    assert!(
        (f - 3500.0).abs() < 30.0,
        "force {f} N with a +500 N biased estimate"
    );
}

#[test]
fn release_returns_to_the_released_position() {
    let mut plant = Plant::new(PlantParams::default());
    plant.advance(0.5, &demand(8000.0));
    assert!(plant.outputs().clamp_force > 7500.0);
    plant.advance(0.55, &demand(0.0));
    assert_eq!(plant.outputs().clamp_force, 0.0);
    assert_eq!(plant.internals().mode, Mode::Clearance);
    plant.advance(1.5, &demand(0.0));
    let o = plant.outputs();
    assert!(o.motor_angle.abs() < 0.05, "angle {}", o.motor_angle);
    assert_eq!(o.clamp_force, 0.0);
}

#[test]
fn sensors_are_quantised_and_noisy() {
    let params = PlantParams {
        current_offset: 0.02,
        current_ripple: 0.0,
        current_offset_drift: 0.0,
        force_sensor_tau: 0.0,
        force_sensor_hysteresis: 0.0,
        ..PlantParams::default()
    };
    let res = std::f64::consts::TAU / 1000.0;
    let lsb = 40.0 / 2048.0;
    let mut plant = Plant::new(params);
    let (mut current_sum, mut current_sq, mut force_sq, mut n) = (0.0, 0.0, 0.0, 0.0);
    run_profile(&mut plant, Profile::Stepwise, 1.0, |_, p| {
        let o = p.outputs();
        let counts = o.motor_angle / res;
        assert!((counts - counts.round()).abs() < 1e-6);
        assert!(p.internals().motor_angle - o.motor_angle < res + 1e-12);
        let codes = o.motor_current_q / lsb;
        assert!((codes - codes.round()).abs() < 1e-6);
        let e = o.motor_current_q - p.internals().current_q;
        current_sum += e;
        current_sq += e * e;
        force_sq += (o.clamp_force_sensor - o.clamp_force).powi(2);
        n += 1.0;
    });
    let offset = current_sum / n;
    let std = (current_sq / n - offset * offset).sqrt();
    assert!((offset - 0.02).abs() < 0.01, "offset {offset}");
    assert!((0.04..0.06).contains(&std), "current noise {std}");
    let force_std = (force_sq / n).sqrt();
    assert!((7.0..9.0).contains(&force_std), "force noise {force_std}");
}

#[test]
fn force_hold_creeps_as_the_caliper_relaxes() {
    let mut plant = Plant::new(PlantParams::default());
    plant.advance(0.2, &demand(5000.0));
    let early = plant.internals();
    plant.advance(3.0, &demand(5000.0));
    let late = plant.internals();
    // The clamp force is held, so the elastic part grows by what the Maxwell branches lose.
    assert!((plant.outputs().clamp_force - 5000.0).abs() < 30.0);
    let gain = late.elastic_force - early.elastic_force;
    let relaxed = early.viscoelastic_force - late.viscoelastic_force;
    assert!(gain > 150.0, "elastic force gain {gain} N");
    assert!(
        (gain - relaxed).abs() < 0.2 * relaxed,
        "elastic gain {gain} N vs relaxed {relaxed} N"
    );
    assert!(late.motor_angle > early.motor_angle);
    assert!(late.viscoelastic_force.abs() < 0.1 * early.viscoelastic_force.abs());
}

#[test]
fn variation_knobs_act() {
    let hold = |params: PlantParams| {
        let mut plant = Plant::new(params);
        plant.advance(0.5, &demand(5000.0));
        (plant.internals().motor_angle, plant.outputs().clamp_force)
    };
    let (theta_nominal, f_nominal) = hold(PlantParams::default());
    let (theta_stiff, f_stiff) = hold(PlantParams {
        stiffness_scale: 1.3,
        ..PlantParams::default()
    });
    let (theta_gap, _) = hold(PlantParams {
        air_gap: 0.4e-3,
        ..PlantParams::default()
    });
    assert!((f_nominal - 5000.0).abs() < 50.0 && (f_stiff - 5000.0).abs() < 50.0);
    assert!(theta_stiff < theta_nominal - 0.5);
    assert!((theta_gap - theta_nominal - 0.1e-3 / 1.889e-5).abs() < 0.3);
}

#[test]
fn degenerate_parameters_do_not_panic() {
    let zero = PlantParams {
        dt: 0.0,
        inertia: 0.0,
        inductance: 0.0,
        resistance: 0.0,
        gamma: 0.0,
        stribeck_speed: 0.0,
        encoder_counts: 0,
        current_adc_bits: 0,
        maxwell_tau: [0.0, -1.0],
        ..PlantParams::default()
    };
    let huge = PlantParams {
        dt: 1.0,
        current_limit: -5.0,
        supply_voltage: 1e300,
        current_adc_bits: u32::MAX,
        ..PlantParams::default()
    };
    for params in [zero, huge] {
        let mut plant = Plant::new(params);
        for (k, d) in [1e12, -1e12, 0.0, 5000.0].into_iter().enumerate() {
            plant.advance(1e-3 * (k + 1) as f64, &demand(d));
            let _ = plant.outputs();
        }
        plant.advance(f64::NAN, &demand(1.0));
        plant.advance(-1.0, &demand(1.0));
    }
}

/// In a hold the rotor stands, so the phase-offset ripple is a constant offset of the measured
/// q current: current_ripple * sin(pole_pairs * theta), plus the offset drift with the winding
/// temperature (noise off; within one ADC code).
#[test]
fn current_sensor_ripple_and_drift_follow_the_rotor_angle_and_winding_temperature() {
    let params = PlantParams {
        current_noise_std: 0.0,
        current_ripple: 0.1,
        ..PlantParams::default()
    };
    let lsb = params.current_adc_range / 2048.0;
    let (ripple, pairs, drift) = (
        params.current_ripple,
        params.pole_pairs,
        params.current_offset_drift,
    );
    let mut plant = Plant::new(params);
    plant.advance(1.0, &demand(6000.0));
    for k in 1..=500 {
        plant.advance(1.0 + k as f64 * 1e-4, &demand(6000.0));
        let x = plant.internals();
        let error = plant.outputs().motor_current_q - x.current_q;
        let heat = plant.drift().motor_temperature - 20.0;
        let expected = ripple * (pairs * x.motor_angle).sin() + drift * heat;
        assert!(
            (error - expected).abs() <= 0.5 * lsb + 1e-9,
            "{error} vs {expected}"
        );
    }
    assert!(plant.drift().motor_temperature > 20.0);
}

/// A frozen encoder in an apply to 7 kN from a 1.25 kN hold, reported 5 ms after its onset
/// (the estimator's detection delay) until 50 ms after it ends (its recovery): with the report
/// the controller runs on the back-EMF speed, within 60 rad/s of the rotor's (hundreds of
/// rad/s in the apply), the peak stays within 1 % of the demand and the force is back on it 0.5 s
/// after the fault; without it the speed loop, reading a still rotor, drives the force past
/// 1.7 x the demand.
#[test]
fn a_reported_frozen_encoder_leaves_the_brake_controllable() {
    let onset = 1.0;
    let duration = 0.3;
    let run = |report: bool| {
        let params = PlantParams {
            fault_kind: 7,
            fault_start: onset,
            fault_duration: duration,
            ..PlantParams::default()
        };
        let mut plant = Plant::new(params);
        let (mut peak, mut speed_error, mut end) = (0.0_f64, 0.0_f64, 0.0);
        let n = (1.8 / SAMPLE_INTERVAL).round() as usize;
        for k in 1..=n {
            let t = k as f64 * SAMPLE_INTERVAL;
            let inputs = Inputs {
                force_demand: if t < onset { 1250.0 } else { 7000.0 },
                encoder_fault: report && t >= onset + 5e-3 && t < onset + duration + 0.05,
                ..Inputs::default()
            };
            plant.advance(t, &inputs);
            let o = plant.outputs();
            peak = peak.max(o.clamp_force);
            if inputs.encoder_fault {
                let i = plant.internals();
                speed_error = speed_error.max((i.observed_speed - o.motor_speed).abs());
            }
            end = o.clamp_force;
        }
        (peak, speed_error, end)
    };
    let (peak, speed_error, end) = run(true);
    assert!(peak <= 1.01 * 7000.0, "peak {peak} N");
    assert!(speed_error < 60.0, "back-EMF speed {speed_error} rad/s off");
    assert!((end - 7000.0).abs() < 100.0, "force {end} N at the end");
    let (unreported, _, _) = run(false);
    assert!(
        unreported > 1.7 * 7000.0,
        "peak {unreported} N without the report"
    );
}
