//! Measures the closed-loop figures of the default plant: step response, force-loop bandwidth,
//! apply/release torque band, tracking and runtime of the 32 s stepwise run.
//! Meant to be run as an optimised build (the runtime figure is meaningless otherwise).

use plant::profiles::SAMPLE_INTERVAL;
use plant::{Inputs, Plant, PlantParams, Profile};
use std::f64::consts::TAU;
use std::time::Instant;

fn demand(force_demand: f64) -> Inputs {
    Inputs {
        force_demand,
        ..Inputs::default()
    }
}

/// 0 -> `level` step from the released position: (10-90 % rise time, time to 90 %, overshoot,
/// 1 % settling time, mean steady-state error over the last 0.3 s of a 1 s hold).
fn step_response(level: f64) -> (f64, f64, f64, f64, f64) {
    let mut plant = Plant::new(PlantParams::default());
    let (mut t10, mut t90, mut peak, mut settle) = (f64::NAN, f64::NAN, 0.0_f64, 0.0);
    let (mut err_sum, mut err_n) = (0.0, 0);
    let n = (1.0 / SAMPLE_INTERVAL).round() as usize;
    for k in 1..=n {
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
        if (f - level).abs() > 0.01 * level {
            settle = t;
        }
        if t > 0.7 {
            err_sum += level - f;
            err_n += 1;
        }
    }
    (
        t90 - t10,
        t90,
        peak / level - 1.0,
        settle,
        err_sum / err_n as f64,
    )
}

/// Small-signal gain of exact force over demand at `f` Hz around `mean`.
fn frequency_response(mean: f64, amplitude: f64, f: f64) -> f64 {
    let mut plant = Plant::new(PlantParams::default());
    let mut t = 0.0;
    while t < 0.5 {
        t += SAMPLE_INTERVAL;
        plant.advance(t, &demand(mean));
    }
    let periods = (2.0 * f).ceil().max(4.0);
    let t_settle = t + 3.0 / f.min(10.0);
    let t_end = t_settle + periods / f;
    let (mut c, mut s, mut cd, mut sd) = (0.0, 0.0, 0.0, 0.0);
    while t < t_end {
        t += SAMPLE_INTERVAL;
        let phase = TAU * f * (t - 0.5);
        let d = mean + amplitude * phase.sin();
        plant.advance(t, &demand(d));
        if t > t_settle {
            let y = plant.outputs().clamp_force - mean;
            c += y * phase.cos();
            s += y * phase.sin();
            cd += (d - mean) * phase.cos();
            sd += (d - mean) * phase.sin();
        }
    }
    (c * c + s * s).sqrt() / (cd * cd + sd * sd).sqrt()
}

/// Mean motor torque km*iq on apply and on release within +-0.3 rad of the angle where the
/// elastic force is `level`, from the slow ramp profile; also the mean clamp forces there.
fn torque_band(level: f64) -> (f64, f64, f64, f64) {
    let params = PlantParams::default();
    let theta_c = params.contact_angle();
    let theta_level = (0..200_000)
        .map(|k| theta_c + k as f64 * 1e-4)
        .find(|&th| params.elastic_force(th) >= level)
        .unwrap_or(theta_c);
    let mut plant = Plant::new(params);
    let profile = Profile::Ramp;
    let mut acc = [(0.0, 0.0, 0usize); 2];
    for k in 1..=profile.sample_count() {
        let t = k as f64 * SAMPLE_INTERVAL;
        let d = profile.demand(t);
        plant.advance(t, &demand(d));
        let x = plant.internals();
        if (x.motor_angle - theta_level).abs() < 0.3 {
            let rising = profile.demand(t + 0.01) > d;
            let a = &mut acc[usize::from(!rising)];
            a.0 += x.motor_torque;
            a.1 += plant.outputs().clamp_force;
            a.2 += 1;
        }
    }
    let m = |a: (f64, f64, usize)| (a.0 / a.2 as f64, a.1 / a.2 as f64);
    let (ta, fa) = m(acc[0]);
    let (tr, fr) = m(acc[1]);
    (ta, tr, fa, fr)
}

fn main() {
    for level in [1000.0, 5000.0, 9000.0] {
        let (rise, t90, overshoot, settle, error) = step_response(level);
        println!(
            "0 -> {level:.0} N step: rise 10-90 % {:.1} ms, 90 % at {:.1} ms, overshoot {:.2} %, \
             1 % settling {:.1} ms, steady-state error {:.2} N",
            rise * 1e3,
            t90 * 1e3,
            overshoot * 100.0,
            settle * 1e3,
            error
        );
    }
    for mean in [1000.0, 5000.0, 8000.0] {
        let mut previous = (0.0, 1.0);
        let mut bandwidth = f64::NAN;
        for &f in &[
            1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 28.0, 40.0, 56.0, 80.0, 110.0,
        ] {
            let g = frequency_response(mean, 250.0, f);
            let target = 0.5_f64.sqrt();
            if bandwidth.is_nan() && g < target {
                let (f0, g0) = previous;
                bandwidth = f0 + (f - f0) * (g0 - target) / (g0 - g);
            }
            previous = (f, g);
        }
        println!("force-loop bandwidth (-3 dB, +-250 N around {mean:.0} N): {bandwidth:.1} Hz");
    }
    let (ta, tr, fa, fr) = torque_band(5000.0);
    println!(
        "ramp at the 5 kN angle: apply torque {:.2} mN m (F {:.0} N), release {:.2} mN m \
         (F {:.0} N), band {:.2} mN m",
        ta * 1e3,
        fa,
        tr * 1e3,
        fr,
        (ta - tr) * 1e3
    );
    let profile = Profile::Stepwise;
    let mut plant = Plant::new(PlantParams::default());
    let (mut max_force, mut sq, mut n) = (0.0_f64, 0.0, 0usize);
    let start = Instant::now();
    for k in 1..=profile.sample_count() {
        let t = k as f64 * SAMPLE_INTERVAL;
        let d = profile.demand(t);
        plant.advance(t, &demand(d));
        let f = plant.outputs().clamp_force;
        max_force = max_force.max(f);
        sq += (d - f) * (d - f);
        n += 1;
    }
    let elapsed = start.elapsed();
    println!(
        "stepwise 32 s: {:.3} s wall time ({} samples), max force {:.0} N, rms tracking error {:.0} N",
        elapsed.as_secs_f64(),
        n,
        max_force,
        (sq / n as f64).sqrt()
    );
}
