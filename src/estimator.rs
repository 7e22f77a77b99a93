//! The virtual clamping-force sensor: per sample, the dynamic stiffness model (Eq. 14), the
//! torque balance model (Eq. 8-10) and the Kalman filter that fuses them (Eq. 15-21).

use std::fmt;

use nalgebra::{Matrix1, Vector1, U1};
use serde::{Deserialize, Serialize};
use thiserror::Error;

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
    ///
    /// # Errors
    /// The first violated check, as a [`ParamError`] naming the parameter by its FMU variable
    /// name, its value and the bound.
    pub fn validate(&self) -> Result<(), ParamError> {
        let (s, tb) = (&self.stiffness, &self.torque_balance);
        let constants = [
            ("stiffness_a3", s.a3),
            ("stiffness_a2", s.a2),
            ("stiffness_a1", s.a1),
            ("stiffness_a0", s.a0),
            ("contact_angle", s.contact_angle),
            ("torque_constant", tb.torque_constant),
            ("inertia", tb.inertia),
            ("gear_gain", tb.gear_gain),
            ("friction_torque", tb.friction_torque),
            ("friction_load_coefficient", tb.friction_load_coefficient),
        ];
        if let Some(&(parameter, value)) = constants.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ParamError::NotFinite { parameter, value });
        }
        let bound = |parameter, value: f64, bound: Bound| {
            if bound.holds(value) {
                Ok(())
            } else {
                Err(ParamError::OutOfBounds {
                    parameter,
                    value,
                    bound,
                })
            }
        };
        bound("sample_period", self.sample_period, Bound::Above(0.0))?;
        bound(
            "measurement_noise",
            self.measurement_noise,
            Bound::Above(0.0),
        )?;
        bound("process_noise", self.process_noise, Bound::AtLeast(0.0))?;
        bound(
            "initial_covariance",
            self.initial_covariance,
            Bound::AtLeast(0.0),
        )?;
        if !Bound::Above(tb.friction_load_coefficient).holds(tb.gear_gain) {
            return Err(ParamError::NotAbove {
                parameter: "gear_gain",
                value: tb.gear_gain,
                other: "friction_load_coefficient",
                other_value: tb.friction_load_coefficient,
            });
        }
        bound("standstill_speed", tb.standstill_speed, Bound::Above(0.0))?;
        bound(
            "differentiator_bandwidth",
            self.differentiator_bandwidth,
            Bound::Above(0.0),
        )?;
        let samples = self.differentiator_bandwidth * self.sample_period;
        if !Bound::AtMost(Differentiator::MAX_BANDWIDTH_SAMPLES).holds(samples) {
            return Err(ParamError::BandwidthTooHigh {
                samples,
                bandwidth: self.differentiator_bandwidth,
                max: Differentiator::MAX_BANDWIDTH_SAMPLES,
            });
        }
        bound("angle_limit", self.angle_limit, Bound::Above(0.0))?;
        bound("current_limit", self.current_limit, Bound::Above(0.0))
    }
}

/// A bound on one parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// `> value`.
    Above(f64),
    /// `>= value`.
    AtLeast(f64),
    /// `<= value`.
    AtMost(f64),
}

impl Bound {
    /// Whether `value` satisfies the bound (NaN never does).
    pub fn holds(self, value: f64) -> bool {
        match self {
            Bound::Above(b) => value > b,
            Bound::AtLeast(b) => value >= b,
            Bound::AtMost(b) => value <= b,
        }
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Bound::Above(b) => write!(f, "> {}", Num(b)),
            Bound::AtLeast(b) => write!(f, ">= {}", Num(b)),
            Bound::AtMost(b) => write!(f, "<= {}", Num(b)),
        }
    }
}

/// A number in the shorter of its plain and its exponent form (`2`, `1500`, `1e4`, `2e-4`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (plain, exponent) = (format!("{}", self.0), format!("{:e}", self.0));
        f.write_str(if exponent.len() < plain.len() {
            &exponent
        } else {
            &plain
        })
    }
}

/// Why [`EstimatorParams::validate`] refused a parameter set. The message is one line naming
/// the parameter by its FMU variable name (the field name flattened: `stiffness_a0`,
/// `contact_angle`, `torque_constant`, ..., `current_limit`), its value and the bound.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ParamError {
    /// A model constant is NaN or infinite.
    #[error("{parameter} = {} must be finite", Num(*.value))]
    NotFinite { parameter: &'static str, value: f64 },
    /// A parameter is outside its bound.
    #[error("{parameter} = {} must be {bound}", Num(*.value))]
    OutOfBounds {
        parameter: &'static str,
        value: f64,
        bound: Bound,
    },
    /// A parameter must exceed another one.
    #[error("{parameter} = {} must be > {other} = {}", Num(*.value), Num(*.other_value))]
    NotAbove {
        parameter: &'static str,
        value: f64,
        other: &'static str,
        other_value: f64,
    },
    /// The differentiator is too fast for the sample period
    /// ([`Differentiator::MAX_BANDWIDTH_SAMPLES`]).
    #[error(
        "differentiator_bandwidth * sample_period = {} (differentiator_bandwidth = {}) must be <= {}",
        Num(*.samples), Num(*.bandwidth), Num(*.max)
    )]
    BandwidthTooHigh {
        samples: f64,
        bandwidth: f64,
        max: f64,
    },
}

impl ParamError {
    /// The FMU variable name of the refused parameter.
    pub fn parameter(&self) -> &'static str {
        match self {
            ParamError::NotFinite { parameter, .. }
            | ParamError::OutOfBounds { parameter, .. }
            | ParamError::NotAbove { parameter, .. } => parameter,
            ParamError::BandwidthTooHigh { .. } => "differentiator_bandwidth",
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
    /// The real outputs, in the order of [`Output::REALS`] (the FMU's outputs).
    pub fn reals(&self) -> [f64; 6] {
        Output::REALS.map(|o| o.of(self))
    }
}

/// The estimator's outputs: the one list of them, in the order of the FMU's output variables
/// (value references 10 to 16). Whoever writes the outputs as columns (the recordings of the
/// calibration, the CSV of `virtual-bench estimate`) derives its columns from [`Output::ALL`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Output {
    /// [`Estimate::clamp_force`].
    ClampForce,
    /// [`Estimate::stiffness`].
    ClampForceStiffness,
    /// [`Estimate::torque`].
    ClampForceTorque,
    /// [`Estimate::gain`].
    KalmanGain,
    /// [`Estimate::covariance`].
    ErrorCovariance,
    /// [`Estimate::innovation`].
    Innovation,
    /// [`Estimate::status`] as its code.
    EstimatorStatus,
}

impl Output {
    /// Every output, in the order of the FMU's output variables.
    pub const ALL: [Output; 7] = [
        Output::ClampForce,
        Output::ClampForceStiffness,
        Output::ClampForceTorque,
        Output::KalmanGain,
        Output::ErrorCovariance,
        Output::Innovation,
        Output::EstimatorStatus,
    ];

    /// The real outputs (every output but the integer `estimator_status`).
    pub const REALS: [Output; 6] = [
        Output::ClampForce,
        Output::ClampForceStiffness,
        Output::ClampForceTorque,
        Output::KalmanGain,
        Output::ErrorCovariance,
        Output::Innovation,
    ];

    /// The name of the FMU output variable.
    pub const fn name(self) -> &'static str {
        match self {
            Output::ClampForce => "clamp_force",
            Output::ClampForceStiffness => "clamp_force_stiffness",
            Output::ClampForceTorque => "clamp_force_torque",
            Output::KalmanGain => "kalman_gain",
            Output::ErrorCovariance => "error_covariance",
            Output::Innovation => "innovation",
            Output::EstimatorStatus => "estimator_status",
        }
    }

    /// The value of this output in `e` (the status as its code, exactly representable).
    pub fn of(self, e: &Estimate) -> f64 {
        match self {
            Output::ClampForce => e.clamp_force,
            Output::ClampForceStiffness => e.stiffness,
            Output::ClampForceTorque => e.torque,
            Output::KalmanGain => e.gain,
            Output::ErrorCovariance => e.covariance,
            Output::Innovation => e.innovation,
            Output::EstimatorStatus => f64::from(e.status as u8),
        }
    }
}

impl fmt::Display for Output {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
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
/// (`calibration::tune` of the calibration crate) both run the filter through this function.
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
        let message = |p: EstimatorParams| {
            let e = p.validate().unwrap_err();
            let text = e.to_string();
            assert!(!text.contains('\n') && text.len() < 120, "{text}");
            assert!(text.starts_with(e.parameter()), "{text}");
            text
        };
        let d = EstimatorParams::DOCUMENTED;
        assert_eq!(
            message(EstimatorParams {
                differentiator_bandwidth: 1e4,
                ..d
            }),
            "differentiator_bandwidth * sample_period = 2 (differentiator_bandwidth = 1e4) must be <= 0.5"
        );
        assert_eq!(
            message(EstimatorParams {
                measurement_noise: 0.0,
                ..d
            }),
            "measurement_noise = 0 must be > 0"
        );
        assert_eq!(
            message(EstimatorParams {
                process_noise: -2.5,
                ..d
            }),
            "process_noise = -2.5 must be >= 0"
        );
        let mut nan = d;
        nan.stiffness.a0 = f64::NAN;
        assert_eq!(message(nan), "stiffness_a0 = NaN must be finite");
        let mut gear = d;
        gear.torque_balance.gear_gain = 1e-6;
        assert_eq!(
            message(gear),
            "gear_gain = 1e-6 must be > friction_load_coefficient = 2.62e-6"
        );
        assert_eq!(
            message(EstimatorParams {
                current_limit: 0.0,
                ..d
            }),
            "current_limit = 0 must be > 0"
        );
    }

    #[test]
    fn outputs_are_the_reals_and_the_status_in_fmu_order() {
        let e = Estimate {
            clamp_force: 1.0,
            stiffness: 2.0,
            torque: 3.0,
            gain: 4.0,
            covariance: 5.0,
            innovation: 6.0,
            status: SampleStatus::OutOfRange,
        };
        assert_eq!(e.reals(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(Output::ALL.map(|o| o.of(&e))[6], 2.0);
        assert_eq!(Output::ALL[..6], Output::REALS);
    }
}
