//! The virtual clamping-force sensor: per sample, the dynamic stiffness model (Eq. 14), the
//! torque balance model (Eq. 8-10) and the Kalman filter that fuses them (Eq. 15-21).

use nalgebra::{Matrix1, Vector1, U1};
use serde::{Deserialize, Serialize};

use crate::kalman::KalmanFilter;
use crate::stiffness::StiffnessParams;
use crate::torque_balance::{Differentiator, TorqueBalanceParams};

/// Every constant of the estimator. Field names are the FMU's parameter names without their
/// group prefix; the parameter file of the calibration tool is this struct as JSON.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    pub stiffness: StiffnessParams,
    pub torque_balance: TorqueBalanceParams,
    /// Bandwidth of the encoder differentiator of the torque balance model [rad/s].
    pub differentiator_bandwidth: f64,
    /// Q of Eq. (18) [N^2].
    pub process_noise: f64,
    /// R of Eq. (17) [N^2].
    pub measurement_noise: f64,
    /// P(0|0) [N^2].
    pub initial_covariance: f64,
    /// Period of one estimator update [s].
    pub sample_period: f64,
    /// Largest plausible |motor angle| [rad]; a sample beyond it is rejected.
    pub angle_limit: f64,
    /// Largest plausible |q-axis current| [A]; a sample beyond it is rejected.
    pub current_limit: f64,
}

impl EstimatorParams {
    /// Documented defaults: the constants `emb-calibrate all` identifies on the virtual bench
    /// (Eq. 14, the friction half-band, the standstill speed and the differentiator bandwidth,
    /// rounded) and the plant's datasheet values, with the untuned filter of the method
    /// (Q = R = P0 = 1).
    pub const DOCUMENTED: EstimatorParams = EstimatorParams {
        stiffness: StiffnessParams {
            a3: 1.27,
            a2: 1.36,
            a1: 147.8,
            a0: 0.0,
            contact_angle: 16.375,
        },
        torque_balance: TorqueBalanceParams {
            torque_constant: 21.7e-3,
            inertia: 4.6e-6,
            gear_gain: 1.889e-5,
            friction_torque: 10.98e-3,
            friction_load_coefficient: 2.62e-6,
            standstill_speed: 1500.0,
        },
        differentiator_bandwidth: 1000.0,
        process_noise: 1.0,
        measurement_noise: 1.0,
        initial_covariance: 1.0,
        sample_period: 2e-4,
        angle_limit: 1.0e4,
        current_limit: 200.0,
    };

    /// Checks what the equations need to be well defined and stable.
    pub fn validate(&self) -> Result<(), String> {
        let tb = &self.torque_balance;
        let checks = [
            (self.sample_period > 0.0, "sample_period must be > 0"),
            (
                self.measurement_noise > 0.0,
                "measurement_noise (R) must be > 0",
            ),
            (self.process_noise >= 0.0, "process_noise (Q) must be >= 0"),
            (
                self.initial_covariance >= 0.0,
                "initial_covariance (P0) must be >= 0",
            ),
            (
                tb.gear_gain > tb.friction_load_coefficient,
                "gear_gain must exceed friction_load_coefficient",
            ),
            (tb.standstill_speed > 0.0, "standstill_speed must be > 0"),
            (
                self.differentiator_bandwidth > 0.0
                    && self.differentiator_bandwidth * self.sample_period
                        <= Differentiator::MAX_BANDWIDTH_SAMPLES,
                "differentiator_bandwidth * sample_period must be in (0, 0.5]",
            ),
            (
                self.angle_limit > 0.0 && self.current_limit > 0.0,
                "angle_limit and current_limit must be > 0",
            ),
        ];
        let values = [
            self.stiffness.a3,
            self.stiffness.a2,
            self.stiffness.a1,
            self.stiffness.a0,
            self.stiffness.contact_angle,
            tb.torque_constant,
            tb.inertia,
            tb.gear_gain,
            tb.friction_torque,
            tb.friction_load_coefficient,
        ];
        if values.iter().any(|v| !v.is_finite()) {
            return Err("every model constant must be finite".into());
        }
        match checks.iter().find(|(ok, _)| !ok) {
            Some((_, why)) => Err(format!("{why} ({self:?})")),
            None => Ok(()),
        }
    }
}

/// `estimator_status`: why the last sample was not used (0 = it was).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SampleStatus {
    #[default]
    Ok = 0,
    /// An input was NaN or infinite: sample skipped, state untouched.
    NonFinite = 1,
    /// An input was beyond `angle_limit` / `current_limit`: sample skipped, state untouched.
    OutOfRange = 2,
    /// `H P H^T + R` was singular: prediction kept, measurement update skipped.
    SingularUpdate = 3,
}

/// The outputs of one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Fused estimate x(k|k) [N].
    pub clamp_force: f64,
    /// Dynamic stiffness model alone, Eq. (14) run on its own output [N].
    pub stiffness: f64,
    /// Torque balance model alone, Eq. (8) [N]; the measurement z(k) of Eq. (21).
    pub torque: f64,
    /// K(k) of Eq. (17).
    pub gain: f64,
    /// P(k|k) of Eq. (19) [N^2].
    pub covariance: f64,
    /// z(k) - x(k|k-1) [N].
    pub innovation: f64,
    pub status: SampleStatus,
}

impl Estimate {
    /// The real outputs in field order, the order of the FMU's outputs.
    pub fn reals(&self) -> [f64; 6] {
        [
            self.clamp_force,
            self.stiffness,
            self.torque,
            self.gain,
            self.covariance,
            self.innovation,
        ]
    }
}

/// The estimator's state between samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VirtualSensor {
    filter: KalmanFilter<U1>,
    differentiator: Differentiator,
    last: Estimate,
}

impl VirtualSensor {
    /// At rest: force 0, P = P0.
    pub fn new(params: &EstimatorParams) -> Self {
        let filter = KalmanFilter::new(Vector1::new(0.0), Matrix1::new(params.initial_covariance));
        let last = Estimate {
            covariance: params.initial_covariance,
            ..Estimate::default()
        };
        VirtualSensor {
            filter,
            differentiator: Differentiator::default(),
            last,
        }
    }

    /// The outputs of the last sample (held over rejected samples, with their status).
    pub fn estimate(&self) -> &Estimate {
        &self.last
    }

    /// Processes one sample of encoder angle [rad] and q-axis current [A].
    pub fn update(&mut self, p: &EstimatorParams, motor_angle: f64, current_q: f64) -> &Estimate {
        if !motor_angle.is_finite() || !current_q.is_finite() {
            self.last.status = SampleStatus::NonFinite;
            return &self.last;
        }
        if motor_angle.abs() > p.angle_limit || current_q.abs() > p.current_limit {
            self.last.status = SampleStatus::OutOfRange;
            return &self.last;
        }
        let stiffness = p.stiffness.force(motor_angle, self.last.stiffness);
        let motion = self.differentiator.update(
            motor_angle,
            current_q,
            p.differentiator_bandwidth,
            p.sample_period,
        );
        let torque = p
            .torque_balance
            .force(motion.current, motion.speed, motion.acceleration);

        let (gain, innovation, status) = fuse(
            &mut self.filter,
            p,
            p.stiffness.input_force(motor_angle),
            torque,
        );
        self.last = Estimate {
            clamp_force: self.filter.x[0],
            stiffness,
            torque,
            gain,
            covariance: self.filter.p[0],
            innovation,
            status,
        };
        &self.last
    }
}

/// One step of the Kalman filter that fuses the two models, Eq. (15)-(21): the prediction with
/// `A = a0` and `B*u = input_force` (Eq. 20), then the update with `H = 1` and `z = torque`
/// (Eq. 21). Returns `(K, innovation, status)`. [`VirtualSensor::update`] and the GA's objective
/// ([`crate::calibration::tune`]) both run the filter through this function.
#[inline]
pub fn fuse(
    filter: &mut KalmanFilter<U1>,
    p: &EstimatorParams,
    input_force: f64,
    torque: f64,
) -> (f64, f64, SampleStatus) {
    filter.predict(
        &Matrix1::new(p.stiffness.a0),
        &Vector1::new(input_force),
        &Matrix1::new(p.process_noise),
    );
    match filter.update(
        &Vector1::new(torque),
        &Matrix1::new(1.0),
        &Matrix1::new(p.measurement_noise),
    ) {
        Some(u) => (u.gain[0], u.innovation[0], SampleStatus::Ok),
        None => (0.0, 0.0, SampleStatus::SingularUpdate),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> EstimatorParams {
        EstimatorParams {
            process_noise: 4.0,
            measurement_noise: 100.0,
            ..EstimatorParams::DOCUMENTED
        }
    }

    #[test]
    fn one_sample_by_hand() {
        let p = params();
        let mut s = VirtualSensor::new(&p);
        let angle = p.stiffness.contact_angle + 10.0;
        let e = *s.update(&p, angle, 1.0);
        let bu = p.stiffness.input_force(angle);
        assert_eq!(e.stiffness, bu);
        // First sample: differentiator at rest, speed 0 => torque = km*iq/gamma.
        assert_eq!(
            e.torque,
            p.torque_balance.torque_constant / p.torque_balance.gear_gain
        );
        let p_prior = p.stiffness.a0 * p.initial_covariance * p.stiffness.a0 + p.process_noise;
        let k = p_prior / (p_prior + p.measurement_noise);
        assert_eq!(e.gain, k);
        assert_eq!(e.innovation, e.torque - bu);
        assert_eq!(e.clamp_force, bu + k * (e.torque - bu));
        assert_eq!(e.covariance, (1.0 - k) * p_prior);
        assert_eq!(e.status, SampleStatus::Ok);
    }

    #[test]
    fn bad_samples_leave_the_state_untouched_and_the_next_good_one_continues() {
        let p = params();
        let mut clean = VirtualSensor::new(&p);
        let mut dirty = VirtualSensor::new(&p);
        for k in 0..100 {
            let (a, i) = (16.0 + 0.1 * k as f64, 2.0 + 0.01 * k as f64);
            clean.update(&p, a, i);
            dirty.update(&p, a, i);
            if k % 10 == 3 {
                for (bad_a, bad_i, why) in [
                    (f64::NAN, i, SampleStatus::NonFinite),
                    (a, f64::INFINITY, SampleStatus::NonFinite),
                    (a, -f64::INFINITY, SampleStatus::NonFinite),
                    (1e300, i, SampleStatus::OutOfRange),
                    (a, 1e10, SampleStatus::OutOfRange),
                ] {
                    let before = dirty.clone();
                    assert_eq!(dirty.update(&p, bad_a, bad_i).status, why);
                    assert_eq!(dirty.filter, before.filter);
                    assert_eq!(dirty.differentiator, before.differentiator);
                    assert_eq!(
                        dirty.last.clamp_force.to_bits(),
                        before.last.clamp_force.to_bits()
                    );
                }
            }
        }
        assert_eq!(clean.filter, dirty.filter);
        assert_eq!(
            clean.estimate().clamp_force.to_bits(),
            dirty.estimate().clamp_force.to_bits()
        );
    }

    #[test]
    fn documented_defaults_are_valid_and_bad_ones_are_named() {
        EstimatorParams::DOCUMENTED.validate().unwrap();
        let bad = EstimatorParams {
            differentiator_bandwidth: 1e4,
            ..EstimatorParams::DOCUMENTED
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .contains("differentiator_bandwidth"));
        let bad = EstimatorParams {
            measurement_noise: 0.0,
            ..EstimatorParams::DOCUMENTED
        };
        assert!(bad.validate().unwrap_err().contains("measurement_noise"));
    }
}
