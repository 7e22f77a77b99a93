//! The adaptive mode (estimator_mode 1) judged on the virtual bench: the method calibrated and
//! the adaptive noise GA-tuned on the nominal plant only, then both modes and both single models
//! evaluated after three apply/release cycles on plant variants the tuning never saw
//! (docs/adaptive.md; `emb-calibrate adaptive` prints the full table).

use std::sync::OnceLock;

use calibration::adaptive::{
    judge, markdown, run, stiffness_step_tracking, tune_adaptive, variants, AdaptiveOutputs,
    Variant,
};
use calibration::recording::Column;
use calibration::tune::TuneOptions;
use calibration::virtual_bench::record;
use calibration::{calibrate, rmse, Reference};
use emb_force::estimator::EstimatorParams;
use ga::GaOptions;
use plant::{PlantParams, Profile};

/// The method calibrated on the nominal bench with the chosen candidate of `./build-fmu`
/// (standstill speed 5 rad/s, bandwidth 600 rad/s), and its adaptive counterpart.
fn calibrated() -> &'static (EstimatorParams, EstimatorParams) {
    static CALIBRATED: OnceLock<(EstimatorParams, EstimatorParams)> = OnceLock::new();
    CALIBRATED.get_or_init(|| {
        let plant = PlantParams::default();
        let base = EstimatorParams {
            differentiator_bandwidth: 600.0,
            ..EstimatorParams::DOCUMENTED
        };
        let stepwise = record(Profile::Stepwise, &plant, &base);
        let ramp = record(Profile::Ramp, &plant, &base);
        let method = calibrate(
            &stepwise,
            &ramp,
            &base,
            Reference::Sensor,
            &TuneOptions::default(),
            (&[5.0], &[]),
            |_, _| {},
        )
        .unwrap()
        .tuning
        .params;
        let adaptive = tune_adaptive(&stepwise, &method, Reference::Sensor, &GaOptions::default())
            .unwrap()
            .params;
        (method, adaptive)
    })
}

#[test]
fn the_adaptive_objective_is_the_sensor_bit_for_bit() {
    let (method, adaptive) = calibrated();
    let rec = record(Profile::Panic, &PlantParams::default(), method);
    let exact = rec.require(Column::ClampForce).unwrap();
    let (estimates, _) = run(&rec, adaptive);
    let fused: Vec<f64> = estimates.iter().map(|e| e.clamp_force).collect();
    let outputs = AdaptiveOutputs::new(&rec, adaptive);
    assert_eq!(
        outputs.rmse(exact, adaptive).to_bits(),
        rmse(&fused, exact).to_bits()
    );
}

/// Stepwise (the training recording's profile, a fresh run) and random (held out).
const PROFILES: [Profile; 2] = [Profile::Stepwise, Profile::Random];

#[test]
fn judged_on_plant_variants() {
    let (method, adaptive) = calibrated();
    let rows = judge(
        &variants(&PlantParams::default()),
        &PROFILES,
        method,
        adaptive,
    );
    println!("{}", markdown(&rows));
    let at = |variant: &str, profile| {
        rows.iter()
            .find(|r| r.variant == variant && r.profile == profile)
            .unwrap()
            .figures
    };
    for profile in PROFILES {
        let nominal = at("nominal", profile);
        // The method's mode is better on the nominal stepwise (measured 348.7 N vs 361.6 N, the
        // "within 2 %" target missed), the adaptive mode on the held-out random (376.6 N vs
        // 508.4 N).
        let bound = if profile == Profile::Stepwise {
            1.05
        } else {
            0.8
        };
        assert!(
            nominal.adaptive <= bound * nominal.method,
            "{profile}: {nominal:?}"
        );
        for row in rows
            .iter()
            .filter(|r| r.profile == profile && r.variant != "nominal")
        {
            let f = row.figures;
            let (c, s) = (f.contact_shift, f.stiffness_scale);
            assert!(c.abs() <= 3.0 && (0.5..=2.0).contains(&s), "{row:?}");
            if row.variant.starts_with("friction") {
                // The curve is untouched there and the half-band follows the friction: the
                // adaptive mode stays within 1.1 x the method's mode (measured 1.04 x and 1.07 x
                // on stepwise, 0.71 x and 0.92 x on random), above the stiffness model on
                // stepwise (the 0.75 x target missed).
                assert!(f.adaptive <= 1.1 * f.method, "{row:?}");
            } else {
                // Curve variants: the adaptive mode beats the method's mode and the better
                // single model on every one (measured at most 0.86 x).
                assert!(f.adaptive <= 0.9 * f.better_model(), "{row:?}");
                assert!(f.adaptive < f.method, "{row:?}");
            }
        }
    }
    // The estimates move the right way, part of the way (the prior toward the calibrated
    // curve holds them back: measured +0.58 rad for +2 rad, +0.31 rad for 1 rad of wear, a
    // scale of 0.88 for 0.8, at the end of stepwise).
    let f = |variant| at(variant, Profile::Stepwise);
    assert!(f("encoder_offset +2 rad").contact_shift > 0.4);
    assert!(f("encoder_offset -2 rad").contact_shift < -0.4);
    assert!(f("pad wear 1 rad").contact_shift > 0.2);
    assert!(f("stiffness_scale 0.8").stiffness_scale < 0.92);
    assert!(f("stiffness_scale 1.25").stiffness_scale > 1.05);
}

#[test]
fn a_knock_back_is_placed_within_its_apply() {
    let (method, adaptive) = calibrated();
    let knocking = PlantParams {
        knock_back_probability: 1.0,
        ..PlantParams::default()
    };
    let rows = judge(
        &[Variant::new("knock_back_probability 1", knocking)],
        &[Profile::City],
        method,
        adaptive,
    );
    let f = rows[0].figures;
    // Every release while the car moves opens the gap by 0.1-0.3 mm, 5-16 rad: the calibrated
    // curve reads kilonewtons too much (measured: the stiffness model 20.2 kN, the method's mode
    // 16.7 kN RMSE); each apply places its own contact (180.3 N, 0.38 x the torque model;
    // 5290.9 N with the bins alone), and the adapted curve stays near the calibrated one
    // (+0.35 rad, a scale of 0.925; with the placement shrunk toward 0, +0.95 rad and 0.70).
    assert!(f.method > 10_000.0, "{f:?}");
    assert!(f.adaptive < 0.5 * f.torque_model, "{f:?}");
    assert!(
        f.contact_shift.abs() < 0.6 && f.stiffness_scale > 0.85,
        "{f:?}"
    );
}

#[test]
fn a_stiffness_step_is_followed_more_slowly_than_two_seconds() {
    let (_, adaptive) = calibrated();
    let step = stiffness_step_tracking(
        &PlantParams::default(),
        adaptive,
        Profile::Stepwise,
        16.0,
        1.2,
    );
    println!("stiffness_scale 1 -> 1.2 at 16 s of stepwise: {step:?}");
    // The estimate moves toward the new stiffness, but with 20 s of forgetting it is not within
    // 10 % of the step 2 s later: the "tracked within 2 s" target is missed, asserted as a strict
    // expected failure (a fix must update this test and docs/adaptive.md).
    assert!(step.at_end > step.at_step, "{step:?}");
    assert!(step.settled.is_none_or(|t| t > 2.0), "{step:?}");
}

#[test]
fn the_adaptive_mode_serves_longer_communication_steps() {
    use emb_force::estimator::VirtualSensor;
    let (method, adaptive) = calibrated();
    let plant = PlantParams {
        encoder_offset: 2.0,
        ..PlantParams::default()
    };
    let rec =
        calibration::adaptive::Variant::new("offset", plant).record(Profile::Stepwise, method);
    let (angle, current) = (rec.motor_angle(), rec.motor_current_q());
    let exact = rec.require(Column::ClampForce).unwrap();
    let from = calibration::adaptive::after_three_cycles(rec.require(Column::ForceDemand).unwrap());
    // Every `every`-th sample of the 0.2 ms recording, one step of `every` sample periods.
    let at = |p: &EstimatorParams, every: usize| {
        let d = p.at_step(every as f64 * p.sample_period);
        let mut sensor = VirtualSensor::new(p);
        let (mut estimate, mut reference) = (Vec::new(), Vec::new());
        for k in (0..rec.len()).step_by(every) {
            let e = sensor.step(p, &d, angle[k], current[k]);
            if k >= from {
                estimate.push(e.clamp_force);
                reference.push(exact[k]);
            }
        }
        (rmse(&estimate, &reference), sensor.curve_estimate(p))
    };
    let (fine, curve) = at(adaptive, 1);
    for every in [5, 10] {
        let (coarse, coarse_curve) = at(adaptive, every);
        let (method_coarse, _) = at(method, every);
        println!(
            "encoder_offset +2 rad, stepwise sampled every {} ms: adaptive {coarse:.1} N (0.2 ms: {fine:.1} N), method {method_coarse:.1} N; curve {coarse_curve:?} (0.2 ms: {curve:?})",
            0.2 * every as f64
        );
        // The adaptation sees the same curve at any step (measured within 0.18 rad and 0.08 at
        // the end); the fused estimate, which weights the torque model in motion 3.6 x as much
        // as the method's, loses to the coarser torque model (measured 1.37 x at 1 ms, 1.26 x at
        // 2 ms: the 1.1 x / 1.25 x targets of the method's step guidance missed) but
        // stays far below the method's mode on this drifted brake.
        assert!((coarse_curve.0 - curve.0).abs() < 0.25, "{coarse_curve:?}");
        assert!((coarse_curve.1 - curve.1).abs() < 0.1, "{coarse_curve:?}");
        assert!(coarse < 0.5 * method_coarse, "{coarse} vs {method_coarse}");
    }
}
