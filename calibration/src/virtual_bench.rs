//! The virtual bench run natively: the plant of `plant` and the estimator of
//! [`crate::estimator`] co-simulated with the very loop of the FMU co-simulation harness, so a
//! native recording is bit-identical with one made from the two FMUs.
//!
//! Per sample `k` (communication step `h` = 0.2 ms, `t = k*h`): the demand of the profile at
//! `t` is set, the plant outputs at `t` are read, the estimator processes the encoder angle and
//! the q-axis current once ([`VirtualSensor::update`], as the estimator FMU's `fmi2DoStep` does
//! for one sample), the row for `t` is recorded, and the plant advances to `t + h`.

use plant::profiles::SAMPLE_INTERVAL;
use plant::{Inputs, Plant, PlantParams, Profile};

use emb_force::estimator::{Estimate, EstimatorParams, VirtualSensor};
use crate::recording::{Column, Recording};

/// Records `profile` on the virtual bench: the plant in closed loop on its force sensor, the
/// estimator listening. Every [`Column`] is recorded; the origin is `bench:<profile>`.
pub fn record(profile: Profile, plant: &PlantParams, estimator: &EstimatorParams) -> Recording {
    let n = (profile.duration() / SAMPLE_INTERVAL).round() as usize;
    let mut columns: [Vec<f64>; Column::COUNT] = std::array::from_fn(|_| Vec::with_capacity(n));
    let mut bench = Plant::new(plant.clone());
    let mut sensor = VirtualSensor::new(estimator);
    for k in 0..n {
        let t = k as f64 * SAMPLE_INTERVAL;
        let inputs = Inputs {
            force_demand: profile.demand(t),
            ..Inputs::default()
        };
        let out = bench.outputs();
        let e = *sensor.update(estimator, out.motor_angle, out.motor_current_q);
        let row = [
            t,
            inputs.force_demand,
            out.motor_angle,
            out.motor_current_q,
            out.motor_speed,
            out.clamp_force,
            out.clamp_force_sensor,
        ];
        for (column, value) in columns
            .iter_mut()
            .zip(row.into_iter().chain(estimate_row(&e)))
        {
            column.push(value);
        }
        bench.advance(t + SAMPLE_INTERVAL, &inputs);
    }
    Recording::new(
        format!("bench:{profile}"),
        Column::ALL.into_iter().zip(columns),
    )
    .expect("the bench records finite values on an increasing time grid of a whole profile")
}

/// Runs a fresh estimator over `motor_angle` and `motor_current_q`, one
/// [`VirtualSensor::update`] per sample, and hands every sample's outputs to `each`.
pub fn run_estimator(
    motor_angle: &[f64],
    motor_current_q: &[f64],
    p: &EstimatorParams,
    mut each: impl FnMut(usize, &Estimate),
) {
    let mut sensor = VirtualSensor::new(p);
    for (k, (&angle, &current)) in motor_angle.iter().zip(motor_current_q).enumerate() {
        each(k, sensor.update(p, angle, current));
    }
}

/// The estimator re-run offline over a recording's angle and current columns: one
/// [`Estimate`] per sample, as the estimator FMU would have produced them.
pub fn estimate(rec: &Recording, p: &EstimatorParams) -> Vec<Estimate> {
    let mut out = Vec::with_capacity(rec.len());
    run_estimator(rec.motor_angle(), rec.motor_current_q(), p, |_, e| {
        out.push(*e)
    });
    out
}

/// The estimator output columns of a run, ready for [`Recording::with_columns`].
pub fn estimate_columns(estimates: &[Estimate]) -> impl Iterator<Item = (Column, Vec<f64>)> + '_ {
    const OUTPUTS: [Column; 7] = [
        Column::ClampForceEstimate,
        Column::ClampForceStiffness,
        Column::ClampForceTorque,
        Column::KalmanGain,
        Column::ErrorCovariance,
        Column::Innovation,
        Column::EstimatorStatus,
    ];
    OUTPUTS.into_iter().enumerate().map(move |(i, column)| {
        (
            column,
            estimates.iter().map(|e| estimate_row(e)[i]).collect(),
        )
    })
}

/// The estimator outputs of one sample in [`Column`] order.
fn estimate_row(e: &Estimate) -> [f64; 7] {
    let [force, stiffness, torque, gain, covariance, innovation] = e.reals();
    let status = f64::from(e.status as u8);
    [
        force, stiffness, torque, gain, covariance, innovation, status,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offline_estimate_reproduces_the_recorded_outputs_bit_for_bit() {
        let p = EstimatorParams {
            process_noise: 3.0,
            measurement_noise: 700.0,
            ..EstimatorParams::DOCUMENTED
        };
        let rec = record(Profile::Panic, &PlantParams::default(), &p);
        assert_eq!(rec.len(), 30_000);
        assert_eq!(rec.time()[1], SAMPLE_INTERVAL);
        let recorded = rec.require(Column::ClampForceEstimate).unwrap();
        let offline = estimate(&rec, &p);
        assert!(recorded
            .iter()
            .zip(&offline)
            .all(|(a, b)| a.to_bits() == b.clamp_force.to_bits()));
        let force = rec.require(Column::ClampForce).unwrap();
        let peak = force.iter().copied().fold(0.0, f64::max);
        assert!((9_000.0..10_500.0).contains(&peak), "peak {peak}");
    }
}
