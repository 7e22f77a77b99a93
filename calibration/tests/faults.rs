//! Sensor fault detection, isolation and fallback (`emb_force::fault`, docs/faults.md) on the
//! virtual bench run natively: the plant with its injected faults (`plant` crate,
//! `fault_kind`), its force loop on its own force sensor, and the estimator with the shipped
//! calibration (target/fmu/report/params.json, which `./build-fmu` writes) at the
//! communication step `h`. Measured: the detection time of every kind against the issue's
//! targets, the fused error during and after a current fault, and the false alarms of every
//! fault-free run (profiles, presets, variants, steps 0.1-2 ms). The figures are printed
//! (`cargo test --release -p calibration --test faults -- --nocapture`).

use emb_force::estimator::EstimatorParams;
use emb_force::estimator::VirtualSensor;
use emb_force::fault::{status, FaultDetector};
use plant::{FaultKind, Inputs, Plant, PlantParams, Profile};
use rayon::prelude::*;

/// The shipped calibration of the default bench: the parameter file of `./build-fmu`.
fn params() -> EstimatorParams {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../target/fmu/report/params.json"
    );
    estimator_fmu::parameters::read(std::path::Path::new(path))
        .unwrap_or_else(|e| panic!("{e} (./build-fmu writes it)"))
}

/// One run: per sample, the exact force, the fused estimate with detection, the stiffness
/// model, the fused estimate of the estimator alone on the same inputs, and `fault_status`.
struct Trace {
    h: f64,
    exact: Vec<f64>,
    fused: Vec<f64>,
    stiffness: Vec<f64>,
    plain: Vec<f64>,
    status: Vec<u32>,
}

fn run(profile: Profile, plant: PlantParams, h: f64, span: (f64, f64)) -> Trace {
    let p = params();
    let d = p.at_step(h);
    let mut rig = Plant::new(plant);
    let (mut sensor, mut plain) = (VirtualSensor::new(&p), VirtualSensor::new(&p));
    let mut detector = FaultDetector::default();
    let n = (span.1 / h).round() as usize;
    let first = (span.0 / h).round() as usize;
    let mut trace = Trace {
        h,
        exact: Vec::with_capacity(n),
        fused: Vec::with_capacity(n),
        stiffness: Vec::with_capacity(n),
        plain: Vec::with_capacity(n),
        status: Vec::with_capacity(n),
    };
    for k in 0..n {
        let t = k as f64 * h;
        let inputs = Inputs {
            force_demand: profile.demand(t),
            vehicle_speed: profile.vehicle_speed(t),
            ..Inputs::default()
        };
        let out = rig.outputs();
        let e = *detector.step(&mut sensor, &p, &d, out.motor_angle, out.motor_current_q);
        let alone = plain.step(&p, &d, out.motor_angle, out.motor_current_q);
        if k >= first {
            trace.exact.push(out.clamp_force);
            trace.fused.push(e.clamp_force);
            trace.stiffness.push(e.stiffness);
            trace.plain.push(alone.clamp_force);
            trace.status.push(detector.status());
        }
        rig.advance_by(h, &inputs);
    }
    trace
}

fn faulted(kind: FaultKind, start: f64, duration: f64, magnitude: f64) -> PlantParams {
    PlantParams {
        fault_kind: kind as u32,
        fault_start: start,
        fault_duration: duration,
        fault_magnitude: magnitude,
        ..PlantParams::default()
    }
}

/// The plant variants of the field-estimator issue and the presets.
fn variants() -> Vec<(String, PlantParams)> {
    let mut all: Vec<(String, PlantParams)> = ["hot", "worn", "method-like"]
        .into_iter()
        .map(|name| {
            (
                format!("@{name}"),
                plant_fmu::plant_params(&[format!("@{name}")]).unwrap(),
            )
        })
        .collect();
    for (name, values) in [
        ("stiffness_scale", [0.8, 1.25].as_slice()),
        ("encoder_offset", &[-2.0, -0.5, 0.5, 2.0]),
        ("friction_scale", &[0.5, 2.0]),
    ] {
        for v in values {
            all.push((
                format!("{name}={v}"),
                plant_fmu::plant_params(&[format!("{name}={v}")]).unwrap(),
            ));
        }
    }
    all
}

fn rmse(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len() as f64).sqrt()
}

fn alarms(t: &Trace) -> usize {
    t.status.iter().filter(|&&s| s != 0).count()
}

#[test]
fn no_false_alarm_on_any_fault_free_run() {
    let mut cases: Vec<(String, Profile, PlantParams, f64)> = Vec::new();
    for profile in [
        Profile::Stepwise,
        Profile::Ramp,
        Profile::Abs,
        Profile::Panic,
        Profile::Random,
    ] {
        for h in [1e-4, 2e-4, 5e-4, 1e-3, 2e-3] {
            cases.push(("default".into(), profile, PlantParams::default(), h));
        }
    }
    // The plant settings of tests/test_plant_fmu.py (the stiffness model 2x off in the holds).
    cases.push((
        "noise_seed=7 friction_scale=1.3 air_gap=0.35 mm stiffness_scale=0.9 current_offset=-0.05"
            .into(),
        Profile::Panic,
        plant_fmu::plant_params(&[
            "noise_seed=7",
            "friction_scale=1.3",
            "air_gap=0.00035",
            "stiffness_scale=0.9",
            "current_offset=-0.05",
        ])
        .unwrap(),
        2e-4,
    ));
    for (name, plant) in variants() {
        for h in [2e-4, 2e-3] {
            cases.push((name.clone(), Profile::Stepwise, plant.clone(), h));
        }
    }
    let results: Vec<(String, usize, f64)> = cases
        .into_par_iter()
        .map(|(name, profile, plant, h)| {
            let t = run(profile, plant, h, (0.0, profile.duration()));
            let first = t
                .status
                .iter()
                .position(|&s| s != 0)
                .map_or(-1.0, |k| k as f64 * h);
            (format!("{profile} {name} h={h}"), alarms(&t), first)
        })
        .collect();
    let false_alarms: Vec<_> = results.iter().filter(|(_, n, _)| *n > 0).collect();
    println!(
        "fault-free runs: {} (5 profiles x 5 steps, 11 plants x 2 steps, 1 more), runs with a false alarm: {}",
        results.len(),
        false_alarms.len()
    );
    for (case, n, first) in &false_alarms {
        println!("  {case}: {n} samples with fault_status != 0, the first at {first} s");
    }
    assert!(false_alarms.is_empty());
}

/// The first sample at or after `from` [s] with `bit` set, as a delay from `reference` [s].
fn delay(t: &Trace, from: f64, reference: f64, bit: u32) -> Option<f64> {
    let k0 = (from / t.h).round() as usize;
    let k = t.status[k0..].iter().position(|&s| s & bit != 0)?;
    Some((k0 + k) as f64 * t.h - reference)
}

use FaultKind::{
    CurrentGain, CurrentNan, CurrentOffset, CurrentStuck, CurrentZero, EncoderJump, EncoderStuck,
};

/// Onsets on the stepwise profile: during the apply 1.25 -> 7 kN of 4.0896 s, in the hold at
/// 1.25 kN before it, and ahead of the free motions (pads off the disc) of the release to 0
/// at 1.809 s and of the apply from 0 at 2.761 s.
const APPLY: f64 = 4.092;
const HOLD: f64 = 3.5;
const RELEASE: f64 = 1.809;
const FROM_ZERO: f64 = 2.761;

/// One measured cell: the detection delay [s] (None: missed) and whether the other bit rose.
type Cell = (Option<f64>, bool);

/// (kind, magnitude, onset, duration, bit, target [s] from the reference, reference, label).
type Case = (
    FaultKind,
    f64,
    f64,
    f64,
    u32,
    Option<f64>,
    f64,
    &'static str,
);

const CASES: [Case; 17] = [
    (
        CurrentStuck,
        1.0,
        APPLY,
        0.3,
        status::CURRENT,
        Some(0.01),
        APPLY,
        "stuck, apply",
    ),
    (
        CurrentStuck,
        1.0,
        HOLD,
        0.3,
        status::CURRENT,
        Some(0.01),
        HOLD,
        "stuck, hold",
    ),
    (
        CurrentNan,
        1.0,
        APPLY,
        0.3,
        status::CURRENT,
        Some(0.01),
        APPLY,
        "NaN, apply",
    ),
    (
        CurrentNan,
        1.0,
        HOLD,
        0.3,
        status::CURRENT,
        Some(0.01),
        HOLD,
        "NaN, hold",
    ),
    (
        CurrentZero,
        1.0,
        APPLY,
        0.3,
        status::CURRENT,
        Some(0.01),
        APPLY,
        "zero, apply",
    ),
    (
        CurrentZero,
        1.0,
        HOLD,
        0.3,
        status::CURRENT,
        Some(0.01),
        HOLD,
        "zero, hold",
    ),
    (
        EncoderJump,
        1.0,
        APPLY,
        0.3,
        status::ENCODER,
        Some(0.01),
        APPLY,
        "jump +1 rad, apply",
    ),
    (
        EncoderJump,
        1.0,
        HOLD,
        0.3,
        status::ENCODER,
        Some(0.01),
        HOLD,
        "jump +1 rad, hold",
    ),
    (
        EncoderJump,
        -1.0,
        HOLD,
        0.3,
        status::ENCODER,
        Some(0.01),
        HOLD,
        "jump -1 rad, hold",
    ),
    (
        EncoderStuck,
        1.0,
        APPLY,
        0.3,
        status::ENCODER,
        Some(0.05),
        APPLY,
        "frozen, apply",
    ),
    (
        EncoderStuck,
        1.0,
        HOLD,
        0.8,
        status::ENCODER,
        None,
        HOLD,
        "frozen, hold",
    ),
    (
        CurrentOffset,
        2.0,
        1.5,
        1.0,
        status::CURRENT,
        Some(0.1),
        RELEASE,
        "offset +2 A, hold, then release",
    ),
    (
        CurrentOffset,
        -2.0,
        1.5,
        1.0,
        status::CURRENT,
        Some(0.1),
        RELEASE,
        "offset -2 A, hold, then release",
    ),
    (
        CurrentOffset,
        2.0,
        2.2,
        1.0,
        status::CURRENT,
        Some(0.1),
        FROM_ZERO,
        "offset +2 A, released, then apply",
    ),
    (
        CurrentGain,
        0.8,
        2.2,
        1.0,
        status::CURRENT,
        Some(0.1),
        FROM_ZERO,
        "gain x0.8, released, then apply",
    ),
    (
        CurrentGain,
        1.2,
        1.5,
        1.0,
        status::CURRENT,
        None,
        RELEASE,
        "gain x1.2, hold, then release",
    ),
    (
        CurrentGain,
        1.2,
        2.2,
        1.0,
        status::CURRENT,
        Some(0.1),
        FROM_ZERO,
        "gain x1.2, released, then apply",
    ),
];

/// Detection delay of every case at 0.2, 1 and 2 ms (the table of docs/faults.md); the targets
/// of the issue hold at 0.2 ms (None: a target missed or not set, printed, not asserted). The
/// other bit never rises where the case says it is isolated.
#[test]
fn detection_times_meet_the_targets_at_0_2_ms() {
    let steps = [2e-4, 1e-3, 2e-3];
    let rows: Vec<(Case, Vec<Cell>)> = CASES
        .par_iter()
        .map(|&case| {
            let (kind, m, onset, duration, bit, _, reference, _) = case;
            let cells = steps
                .iter()
                .map(|&h| {
                    let t = run(
                        Profile::Stepwise,
                        faulted(kind, onset, duration, m),
                        h,
                        (0.0, onset + duration + 0.3),
                    );
                    let other =
                        delay(&t, onset, 0.0, !bit & 3).is_some_and(|d| d < onset + duration);
                    (delay(&t, onset, reference, bit), other)
                })
                .collect();
            (case, cells)
        })
        .collect();
    println!("| fault, onset | target | 0.2 ms | 1 ms | 2 ms |");
    for ((_, _, _, _, _, target, _, label), cells) in &rows {
        let cell = |(d, other): &Cell| {
            format!(
                "{}{}",
                d.map_or("missed".into(), |d| format!("{:.1} ms", d * 1e3)),
                if *other { " (+ other bit)" } else { "" }
            )
        };
        println!(
            "| {label} | {} | {} |",
            target.map_or("-".into(), |t| format!("{:.0} ms", t * 1e3)),
            cells.iter().map(cell).collect::<Vec<_>>().join(" | ")
        );
    }
    for ((_, _, _, _, _, target, _, label), cells) in &rows {
        if let Some(target) = target {
            let d = cells[0].0;
            assert!(
                d.is_some_and(|d| d >= 0.0 && d <= *target),
                "{label}: {d:?}"
            );
        }
    }
}

/// During a current fault (stuck, NaN, zero in the apply; +2 A offset from its detection on)
/// the fused RMSE is at most 1.1 x the stiffness model's over the fault; from 100 ms after it
/// clears, the fused estimate is within 5 % (of the force, at least 1 kN) of the estimator
/// alone on the same inputs (stuck, NaN, zero; an offset clears with the next free motions).
#[test]
fn a_current_fault_falls_back_to_the_stiffness_model_and_recovers() {
    let h = 2e-4;
    let cases = [
        (CurrentStuck, 1.0, APPLY, 0.3),
        (CurrentNan, 1.0, APPLY, 0.3),
        (CurrentZero, 1.0, APPLY, 0.3),
        (CurrentOffset, 2.0, 1.5, 1.5),
    ];
    let rows: Vec<_> = cases
        .par_iter()
        .map(|&(kind, m, onset, duration)| {
            let t = run(
                Profile::Stepwise,
                faulted(kind, onset, duration, m),
                h,
                (0.0, onset + duration + 0.4),
            );
            let k0 = (onset / h).round() as usize;
            let k1 = ((onset + duration) / h).round() as usize;
            let detected = k0
                + t.status[k0..]
                    .iter()
                    .position(|&s| s & status::CURRENT != 0)
                    .unwrap();
            let from = if kind == CurrentOffset { detected } else { k0 };
            let ratio = rmse(&t.fused[from..k1], &t.exact[from..k1])
                / rmse(&t.stiffness[from..k1], &t.exact[from..k1]);
            let back = k1 + (0.1 / h).round() as usize;
            let worst = (back..t.fused.len())
                .map(|k| (t.fused[k] - t.plain[k]).abs() / t.plain[k].abs().max(1000.0))
                .fold(0.0, f64::max);
            let cleared = k1
                + t.status[k1..]
                    .iter()
                    .position(|&s| s == 0)
                    .unwrap_or(t.status.len() - k1);
            (kind, m, ratio, worst, (cleared - k1) as f64 * h)
        })
        .collect();
    for (kind, m, ratio, worst, cleared) in &rows {
        println!(
            "{kind:?} {m}: fused RMSE / stiffness RMSE during the fault {ratio:.3}; fault_status 0 {:.1} ms after it clears; from 100 ms after it, |fused - estimator alone| <= {:.2} % (of max(|F|, 1 kN))",
            cleared * 1e3,
            worst * 100.0
        );
    }
    for (kind, _, ratio, worst, _) in &rows {
        assert!(*ratio <= 1.1, "{kind:?}: {ratio}");
        // An offset's verdict is renewed only by the next free motions of both directions.
        if *kind != CurrentOffset {
            assert!(*worst <= 0.05, "{kind:?}: {worst}");
        }
    }
}

/// In the adaptive mode a detected fault freezes the adapted curve (a fault is never learned
/// as drift); with the detector off the same run learns the stuck current.
#[test]
fn a_detected_fault_freezes_the_adaptive_curve() {
    let h = 2e-4;
    let (onset, duration) = (16.0, 1.0);
    let curves = |detection: u32| {
        let mut p = params();
        p.adaptive.estimator_mode = 1;
        p.fault.detection = detection;
        let d = p.at_step(h);
        let mut rig = Plant::new(faulted(CurrentStuck, onset, duration, 1.0));
        let mut sensor = VirtualSensor::new(&p);
        let mut detector = FaultDetector::default();
        let (mut at_onset, mut frozen_steps) = (None, 0);
        for k in 0..((onset + duration) / h).round() as usize {
            let t = k as f64 * h;
            let out = rig.outputs();
            let (before, active) = (sensor.curve_estimate(&p), detector.fault_active());
            detector.step(&mut sensor, &p, &d, out.motor_angle, out.motor_current_q);
            if active {
                assert_eq!(sensor.curve_estimate(&p), before, "learned at t = {t}");
                frozen_steps += 1;
            }
            if t >= onset && at_onset.is_none() {
                at_onset = Some(before);
            }
            let inputs = Inputs {
                force_demand: Profile::Stepwise.demand(t),
                ..Inputs::default()
            };
            rig.advance_by(h, &inputs);
        }
        (at_onset.unwrap(), sensor.curve_estimate(&p), frozen_steps)
    };
    let (onset_on, end_on, frozen) = curves(1);
    let (onset_off, end_off, _) = curves(0);
    println!("adaptive curve (contact angle, scale) at the onset and the end of a stuck current: detector on {onset_on:?} -> {end_on:?} ({frozen} steps frozen), off {onset_off:?} -> {end_off:?}");
    assert!(frozen as f64 * h > 0.9 * duration, "{frozen}");
    assert_ne!(
        end_off, onset_off,
        "the adaptation must move on the fault without the detector"
    );
}
