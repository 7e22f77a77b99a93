//! The adaptive mode (estimator_mode 1) judged on the virtual bench: the method calibrated and
//! the adaptive noise GA-tuned on the nominal plant only, then both modes and both single models
//! evaluated after three apply/release cycles on plant variants the tuning never saw
//! (docs/adaptive.md; `emb-calibrate adaptive` prints the full table).

use std::sync::OnceLock;

use calibration::adaptive::{
    figures, judge, markdown, run, stiffness_step_tracking, tune_adaptive, variants,
    AdaptiveOutputs, Variant,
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

#[test]
fn judged_on_plant_variants() {
    let (method, adaptive) = calibrated();
    let rows = judge(
        &variants(&PlantParams::default()),
        &[Profile::Stepwise],
        method,
        adaptive,
    );
    println!("{}", markdown(&rows));
}

#[test]
fn a_stiffness_step_is_tracked() {
    let (_, adaptive) = calibrated();
    let t = stiffness_step_tracking(
        &PlantParams::default(),
        adaptive,
        Profile::Stepwise,
        16.0,
        1.2,
    );
    println!("{t:?}");
}

#[allow(dead_code)]
fn unused(_: Variant) {
    let _ = figures;
}
