//! The virtual clamping-force sensor: per sample, the dynamic stiffness model (Eq. 14), the
//! torque balance model (Eq. 8-10) and the Kalman filter that fuses them (Eq. 15-21).

use std::fmt;

use nalgebra::{Matrix1, Vector1, U1};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::adaptive::{Adaptation, AdaptiveParams};
use crate::fault::{FaultConstants, FaultParams};
use crate::kalman::KalmanFilter;
use crate::stiffness::StiffnessParams;
use crate::torque_balance::{AtRest, Differentiator, TorqueBalanceParams};

/// The bounds of every parameter, `(min, max)` both included, `None` for unbounded: the one
/// declaration of each. The FMU's variable table writes them into modelDescription.xml and
/// checks `fmi2SetReal` against them; [`EstimatorParams::validate`] checks them with the
/// message of [`ParamError::OutOfBounds`].
pub mod bounds {
    /// `(min, max)` of one parameter.
    pub type Bounds = (Option<f64>, Option<f64>);

    /// `> 0`: at least the smallest normal double.
    const POSITIVE: Option<f64> = Some(f64::MIN_POSITIVE);

    pub const NON_NEGATIVE: Bounds = (Some(0.0), None);

    /// alpha_3 [N/rad^3]: a sanity range, far beyond any brake.
    pub const STIFFNESS_A3: Bounds = (Some(-1e4), Some(1e4));
    /// alpha_2 [N/rad^2].
    pub const STIFFNESS_A2: Bounds = (Some(-1e5), Some(1e5));
    /// alpha_1 [N/rad]: the stiffness at contact cannot be negative.
    pub const STIFFNESS_A1: Bounds = (Some(0.0), Some(1e6));
    /// alpha_0 [1]: the pole `exp(-Ts/tau)` of Eq. (11)-(13), inside the unit circle; at most a
    /// time constant of `1e4 Ts` (2 s at 0.2 ms).
    pub const STIFFNESS_A0: Bounds = (Some(0.0), Some(0.9999));
    /// Contact angle [rad].
    pub const CONTACT_ANGLE: Bounds = (Some(-1e3), Some(1e3));
    /// km [N m/A].
    pub const TORQUE_CONSTANT: Bounds = (POSITIVE, Some(10.0));
    /// J [kg m^2].
    pub const INERTIA: Bounds = (Some(0.0), Some(1.0));
    /// gamma [m].
    pub const GEAR_GAIN: Bounds = (POSITIVE, Some(1.0));
    /// Tf0 [N m].
    pub const FRICTION_TORQUE: Bounds = NON_NEGATIVE;
    /// Tf1 [N m/N].
    pub const FRICTION_LOAD_COEFFICIENT: Bounds = (Some(0.0), Some(1.0));
    /// [rad/s].
    pub const STANDSTILL_SPEED: Bounds = (POSITIVE, Some(1e6));
    /// [rad/s]: the step's work grows with it (substeps of at most `0.5 / bandwidth`).
    pub const DIFFERENTIATOR_BANDWIDTH: Bounds = (Some(1.0), Some(1e5));
    /// Q, R, P0 [N^2]: any size is stable (`0 <= K <= 1`); one that overflows is a diverged
    /// filter.
    pub const PROCESS_NOISE: Bounds = NON_NEGATIVE;
    pub const MEASUREMENT_NOISE: Bounds = (POSITIVE, None);
    pub const INITIAL_COVARIANCE: Bounds = NON_NEGATIVE;
    /// The reference period [s]; it also bounds the differentiator's substep.
    pub const SAMPLE_PERIOD: Bounds = (Some(1e-5), Some(1.0));
    /// [rad].
    pub const ANGLE_LIMIT: Bounds = (POSITIVE, Some(1e6));
    /// [A].
    pub const CURRENT_LIMIT: Bounds = (POSITIVE, Some(1e4));
    /// [N].
    pub const FORCE_LIMIT: Bounds = (POSITIVE, Some(1e7));
}

/// Every constant of the estimator. Field names are the FMU's parameter names without their
/// group prefix; the parameter file of the calibration tool is this struct as JSON.
///
/// The constants of Eq. (14) and the noise covariances hold for the reference period
/// `sample_period` (the period of the recording they were identified and tuned on); an update
/// over any other step `h` uses their continuous-time content discretised for `h`
/// ([`EstimatorParams::at_step`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorParams {
    pub stiffness: StiffnessParams,
    pub torque_balance: TorqueBalanceParams,
    /// Bandwidth of the encoder differentiator of the torque balance model [rad/s].
    pub differentiator_bandwidth: f64,
    /// Q of Eq. (18) at the reference period [N^2].
    pub process_noise: f64,
    /// R of Eq. (17) at the reference period [N^2].
    pub measurement_noise: f64,
    /// P(0|0) [N^2].
    pub initial_covariance: f64,
    /// Reference period [s]: the sample period Eq. (14)'s constants, Q and R refer to, and the
    /// longest substep of the differentiator.
    pub sample_period: f64,
    /// Largest plausible |motor angle| [rad]; a sample beyond it is rejected.
    pub angle_limit: f64,
    /// Largest plausible |q-axis current| [A]; a sample beyond it is rejected.
    pub current_limit: f64,
    /// Largest plausible |clamping force| [N]: a fused estimate beyond it (or not finite) is a
    /// diverged filter, restarted from the stiffness model ([`SampleStatus::Diverged`]).
    #[serde(default = "default_force_limit")]
    pub force_limit: f64,
    /// `estimator_mode` and the constants of the adaptive mode ([`crate::adaptive`]).
    #[serde(default)]
    pub adaptive: AdaptiveParams,
    /// The sensor fault detector ([`crate::fault`]).
    #[serde(default)]
    pub fault: FaultParams,
}

fn default_force_limit() -> f64 {
    EstimatorParams::DOCUMENTED.force_limit
}

/// The discretisation of the estimator for one step `h`: what [`VirtualSensor::step`] needs
/// beyond the parameters. It depends on `h` and the fixed parameters only.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Discretisation {
    /// The step [s], snapped ([`EstimatorParams::at_step`]).
    pub step: f64,
    /// Eq. (14) for the step ([`StiffnessParams::at_step`]).
    pub stiffness: StiffnessParams,
    /// `s = (1 - a0(h)^2) / (1 - a0^2)`: Q is multiplied by it (Eq. 18).
    pub process_scale: f64,
    /// `1 / s`: R is multiplied by it (Eq. 17).
    pub measurement_scale: f64,
    /// The differentiator's substeps: their number and length [s].
    pub substeps: u32,
    pub substep: f64,
    /// The torque balance model at rest, for the fault detector ([`crate::fault`]).
    pub at_rest: AtRest,
    /// The fault detector's constants for the step.
    pub fault: FaultConstants,
}

/// Relative tolerance within which a step counts as a whole multiple or fraction of the
/// reference period.
const STEP_TOLERANCE: f64 = 1e-9;

/// Largest `k` of a step `Ts / k` that is snapped.
const MAX_FRACTION: f64 = 1000.0;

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
        force_limit: 1.0e5,
        adaptive: AdaptiveParams::DOCUMENTED,
        fault: FaultParams::DOCUMENTED,
    };

    /// Every Real parameter by its FMU variable name, with its value and its bounds: the
    /// method's, then the fault detector's and the adaptive mode's.
    pub fn table(&self) -> impl Iterator<Item = (&'static str, f64, bounds::Bounds)> {
        let (s, tb) = (&self.stiffness, &self.torque_balance);
        [
            ("stiffness_a3", s.a3, bounds::STIFFNESS_A3),
            ("stiffness_a2", s.a2, bounds::STIFFNESS_A2),
            ("stiffness_a1", s.a1, bounds::STIFFNESS_A1),
            ("stiffness_a0", s.a0, bounds::STIFFNESS_A0),
            ("contact_angle", s.contact_angle, bounds::CONTACT_ANGLE),
            (
                "torque_constant",
                tb.torque_constant,
                bounds::TORQUE_CONSTANT,
            ),
            ("inertia", tb.inertia, bounds::INERTIA),
            ("gear_gain", tb.gear_gain, bounds::GEAR_GAIN),
            (
                "friction_torque",
                tb.friction_torque,
                bounds::FRICTION_TORQUE,
            ),
            (
                "friction_load_coefficient",
                tb.friction_load_coefficient,
                bounds::FRICTION_LOAD_COEFFICIENT,
            ),
            (
                "standstill_speed",
                tb.standstill_speed,
                bounds::STANDSTILL_SPEED,
            ),
            (
                "differentiator_bandwidth",
                self.differentiator_bandwidth,
                bounds::DIFFERENTIATOR_BANDWIDTH,
            ),
            ("process_noise", self.process_noise, bounds::PROCESS_NOISE),
            (
                "measurement_noise",
                self.measurement_noise,
                bounds::MEASUREMENT_NOISE,
            ),
            (
                "initial_covariance",
                self.initial_covariance,
                bounds::INITIAL_COVARIANCE,
            ),
            ("sample_period", self.sample_period, bounds::SAMPLE_PERIOD),
            ("angle_limit", self.angle_limit, bounds::ANGLE_LIMIT),
            ("current_limit", self.current_limit, bounds::CURRENT_LIMIT),
            ("force_limit", self.force_limit, bounds::FORCE_LIMIT),
        ]
        .into_iter()
        .chain(self.fault.table())
        .chain(self.adaptive.table())
    }

    /// Every Integer parameter by its FMU variable name, with its value and its `[min, max]`.
    pub fn integers(&self) -> [(&'static str, u32, (i32, i32)); 2] {
        [
            (
                "estimator_mode",
                self.adaptive.estimator_mode,
                crate::adaptive::bounds::MODE,
            ),
            (
                "fault_detection",
                self.fault.detection,
                crate::fault::bounds::DETECTION,
            ),
        ]
    }

    /// Checks every parameter against its [`bounds`], then what the equations need of the
    /// parameters together.
    ///
    /// # Errors
    /// The first violated check, as a [`ParamError`] naming the parameter by its FMU variable
    /// name, its value and the bound.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (parameter, value, (min, max)) in self.table() {
            if !value.is_finite() {
                return Err(ParamError::NotFinite { parameter, value });
            }
            if min.is_some_and(|m| value < m) || max.is_some_and(|m| value > m) {
                return Err(ParamError::OutOfBounds {
                    parameter,
                    value,
                    bound: Bound(min, max),
                });
            }
        }
        for (parameter, value, (min, max)) in self.integers() {
            let (value, min, max) = (f64::from(value), f64::from(min), f64::from(max));
            if !(min..=max).contains(&value) {
                return Err(ParamError::OutOfBounds {
                    parameter,
                    value,
                    bound: Bound(Some(min), Some(max)),
                });
            }
        }
        let above = |parameter, value: f64, other, other_value: f64| {
            if value > other_value {
                Ok(())
            } else {
                Err(ParamError::NotAbove {
                    parameter,
                    value,
                    other,
                    other_value,
                })
            }
        };
        let tb = &self.torque_balance;
        above(
            "gear_gain",
            tb.gear_gain,
            "friction_load_coefficient",
            tb.friction_load_coefficient,
        )?;
        above(
            "angle_limit",
            self.angle_limit,
            "contact_angle",
            self.stiffness.contact_angle,
        )
    }

    /// The discretisation for a step of `step` seconds (> 0): Eq. (14) with the lag of
    /// Eq. (11)-(13) exact for the step, Q and R carried from the reference period, and the
    /// differentiator's substeps. A step within 1e-9 relative of a whole multiple `k Ts` or
    /// fraction `Ts / k` (`k <= 1000`) of the reference period is taken as exactly that: a master
    /// that computes the step as a difference of times gives it a rounding error, and the
    /// update at `Ts` is then the calibrated one bit for bit.
    pub fn at_step(&self, step: f64) -> Discretisation {
        let ts = self.sample_period;
        let snapped = |ratio: f64| {
            let k = ratio.round();
            ((ratio - k).abs() <= STEP_TOLERANCE * k && k <= MAX_FRACTION.max(ratio)).then_some(k)
        };
        let step = if step == ts {
            step
        } else if step > ts {
            snapped(step / ts).map_or(step, |k| k * ts)
        } else {
            snapped(ts / step).map_or(step, |k| ts / k)
        };
        // Without a lag everything but the differentiator is the same at every step.
        let a0 = self.stiffness.a0;
        let (stiffness, scale) = if a0 == 0.0 {
            (self.stiffness, 1.0)
        } else {
            let at = self.stiffness.at_step(step / ts);
            (at, (1.0 - at.a0 * at.a0) / (1.0 - a0 * a0))
        };
        let bandwidth = self.differentiator_bandwidth;
        let substeps = if step <= ts && bandwidth * step <= Differentiator::MAX_BANDWIDTH_SAMPLES {
            1
        } else {
            Differentiator::substeps(
                step,
                ts.min(Differentiator::MAX_BANDWIDTH_SAMPLES / bandwidth),
            )
        };
        Discretisation {
            step,
            stiffness,
            process_scale: scale,
            measurement_scale: if a0 == 0.0 { 1.0 } else { 1.0 / scale },
            substeps,
            substep: if substeps == 1 {
                step
            } else {
                step / f64::from(substeps)
            },
            at_rest: self.torque_balance.at_rest(),
            fault: FaultConstants::new(&self.fault, a0, step),
        }
    }
}

/// The bounds `(min, max)` of a parameter as a condition: `> 0`, `>= a`, `<= b`, `in [a, b]`,
/// `in (0, b]` (a `min` of `f64::MIN_POSITIVE` reads as `> 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound(pub Option<f64>, pub Option<f64>);

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let positive = |m: f64| m == f64::MIN_POSITIVE;
        match (self.0, self.1) {
            (Some(min), None) if positive(min) => f.write_str("> 0"),
            (Some(min), None) => write!(f, ">= {}", Num(min)),
            (None, Some(max)) => write!(f, "<= {}", Num(max)),
            (Some(min), Some(max)) if positive(min) => write!(f, "in (0, {}]", Num(max)),
            (Some(min), Some(max)) => write!(f, "in [{}, {}]", Num(min), Num(max)),
            (None, None) => f.write_str("finite"),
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
/// `contact_angle`, `torque_constant`, ..., `force_limit`), its value and the bound.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ParamError {
    /// A parameter is NaN or infinite.
    #[error("{parameter} = {} must be finite", Num(*.value))]
    NotFinite { parameter: &'static str, value: f64 },
    /// A parameter is outside its bounds.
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
}

impl ParamError {
    /// The FMU variable name of the refused parameter.
    pub fn parameter(&self) -> &'static str {
        match self {
            ParamError::NotFinite { parameter, .. }
            | ParamError::OutOfBounds { parameter, .. }
            | ParamError::NotAbove { parameter, .. } => parameter,
        }
    }
}

/// Why [`VirtualSensor::check`] refused a state.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("estimator state {quantity} = {} is not finite or beyond force_limit / below 0", Num(*.value))]
pub struct StateError {
    pub quantity: &'static str,
    pub value: f64,
}

/// `estimator_status`: why the last sample was not used (0 = it was).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SampleStatus {
    #[default]
    Ok = 0,
    /// An input was NaN or infinite: sample skipped, state untouched but for the time the next
    /// sample bridges.
    NonFinite = 1,
    /// An input was beyond `angle_limit` / `current_limit`: as `NonFinite`.
    OutOfRange = 2,
    /// `H P H^T + R` was singular: prediction kept, measurement update skipped.
    SingularUpdate = 3,
    /// The fused estimate was not finite or beyond `force_limit`: the filter restarted from the
    /// stiffness model (clamped to `force_limit`) with `P = P0`.
    Diverged = 4,
}

/// The outputs of one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Fused estimate x(k|k) [N].
    pub clamp_force: f64,
    /// Dynamic stiffness model alone, Eq. (14) run on its own output [N].
    pub stiffness: f64,
    /// Torque balance model alone, Eq. (8) [N]; the measurement z(k) of Eq. (21) (in the
    /// adaptive mode through [`Adaptation::measurement`] first).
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
    /// The adaptive mode's curve (untouched in the method's mode).
    adaptation: Adaptation,
    /// Set while a sensor fault is detected ([`crate::fault`]): the adaptive mode's curve holds,
    /// so that a fault is never learned as drift.
    adaptation_frozen: bool,
    /// Seconds of rejected samples since the last one used: the next one is discretised for
    /// the whole interval ([`MAX_BRIDGED_GAP`]).
    skipped: f64,
}

/// Rejected samples are bridged while the interval since the last sample used is at most this
/// long [s]: the next sample is discretised for the whole interval, the differentiator's inputs
/// interpolated over it (as over any long step). After a longer gap the motion over it is
/// unknown: the differentiator restarts at rest on the next sample, which is discretised for
/// its own step (and the step's work stays bounded: at most 10 ms of substeps).
pub const MAX_BRIDGED_GAP: f64 = 10e-3;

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
            adaptation: Adaptation::default(),
            adaptation_frozen: false,
            skipped: 0.0,
        }
    }

    /// Whether this state could have come from [`VirtualSensor::step`] with `p`: every number
    /// finite, the fused estimate within `force_limit`, the covariance not negative.
    ///
    /// # Errors
    /// The first quantity that is not, named.
    pub fn check(&self, p: &EstimatorParams) -> Result<(), StateError> {
        let e = &self.last;
        let numbers = [
            ("x", self.filter.x[0]),
            ("P", self.filter.p[0]),
            ("clamp_force", e.clamp_force),
            ("clamp_force_stiffness", e.stiffness),
            ("clamp_force_torque", e.torque),
            ("kalman_gain", e.gain),
            ("error_covariance", e.covariance),
            ("innovation", e.innovation),
        ];
        let differentiator = self.differentiator.numbers();
        let bad = numbers
            .into_iter()
            .chain(differentiator.iter().map(|&v| ("differentiator", v)))
            .find(|(_, v)| !v.is_finite());
        if let Some((quantity, value)) = bad {
            return Err(StateError { quantity, value });
        }
        if !(self.skipped >= 0.0 && self.skipped.is_finite()) {
            return Err(StateError {
                quantity: "skipped",
                value: self.skipped,
            });
        }
        for (quantity, value) in [("x", self.filter.x[0]), ("clamp_force", e.clamp_force)] {
            if value.abs() > p.force_limit {
                return Err(StateError { quantity, value });
            }
        }
        if self.filter.p[0] < 0.0 {
            return Err(StateError {
                quantity: "P",
                value: self.filter.p[0],
            });
        }
        self.adaptation.check().map_err(|e| StateError {
            quantity: e.quantity,
            value: e.value,
        })
    }

    /// The outputs of the last sample (held over rejected samples, with their status).
    #[inline]
    pub fn estimate(&self) -> &Estimate {
        &self.last
    }

    /// The adaptive mode's state.
    pub fn adaptation(&self) -> &Adaptation {
        &self.adaptation
    }

    /// Freezes (`true`) or releases the adaptive mode's curve: while frozen its estimates hold
    /// (an apply's own contact until free travel).
    #[inline]
    pub fn freeze_adaptation(&mut self, frozen: bool) {
        self.adaptation_frozen = frozen;
    }

    /// The curve of Eq. (14) that the estimator runs on, from the `calibrated` one (that of
    /// a step, or `p.stiffness`): the adaptive mode's, or that one.
    #[inline]
    pub fn curve(&self, p: &EstimatorParams, calibrated: &StiffnessParams) -> StiffnessParams {
        if p.adaptive.adaptive() {
            self.adaptation.curve(calibrated)
        } else {
            *calibrated
        }
    }

    /// The contact angle [rad] and stiffness scale [1] of the curve Eq. (14) runs on: the
    /// adaptive mode's estimates, in the method's mode the calibrated `contact_angle` and 1.
    pub fn curve_estimate(&self, p: &EstimatorParams) -> (f64, f64) {
        if p.adaptive.adaptive() {
            (
                self.adaptation.contact_angle(&p.stiffness),
                self.adaptation.scale(),
            )
        } else {
            (p.stiffness.contact_angle, 1.0)
        }
    }

    /// Seconds of rejected samples since the last one used.
    #[inline]
    pub fn skipped(&self) -> f64 {
        self.skipped
    }

    /// The encoder speed [rad/s] and the filtered current [A] of the last sample.
    #[inline]
    pub fn speed_and_current(&self) -> (f64, f64) {
        self.differentiator.speed_and_current()
    }

    /// Restarts the encoder differentiator: the next sample starts it at rest, as the first
    /// sample does (after an encoder freeze, so that the angle's catch-up is no motion).
    #[inline]
    pub fn restart_motion(&mut self) {
        self.differentiator = Differentiator::default();
    }

    /// Replaces the fused estimate of the last sample, and the filter's state, by `force`, and
    /// its status by `status` (the fallback of [`crate::fault`] on a sensor fault).
    #[inline]
    pub fn fall_back(&mut self, force: f64, status: SampleStatus) {
        self.filter.x[0] = force;
        self.last.clamp_force = force;
        self.last.status = status;
    }

    /// Processes one sample of encoder angle [rad] and q-axis current [A] taken one reference
    /// period after the previous one.
    pub fn update(&mut self, p: &EstimatorParams, motor_angle: f64, current_q: f64) -> &Estimate {
        self.step(p, &p.at_step(p.sample_period), motor_angle, current_q)
    }

    /// Processes one sample taken `d.step` seconds after the previous one, `d` being
    /// [`p.at_step`](EstimatorParams::at_step) of that interval. A rejected sample (NaN,
    /// infinite or beyond its limit) leaves the state as it was but for its time, which the
    /// next sample used bridges ([`MAX_BRIDGED_GAP`]).
    pub fn step(
        &mut self,
        p: &EstimatorParams,
        d: &Discretisation,
        motor_angle: f64,
        current_q: f64,
    ) -> &Estimate {
        self.step_inlined(p, d, motor_angle, current_q)
    }

    /// [`VirtualSensor::step`], inlined where it is called (the fault detector's sample).
    #[inline(always)]
    pub(crate) fn step_inlined(
        &mut self,
        p: &EstimatorParams,
        d: &Discretisation,
        motor_angle: f64,
        current_q: f64,
    ) -> &Estimate {
        if !motor_angle.is_finite() || !current_q.is_finite() {
            self.last.status = SampleStatus::NonFinite;
            self.skipped += d.step;
            return &self.last;
        }
        if motor_angle.abs() > p.angle_limit || current_q.abs() > p.current_limit {
            self.last.status = SampleStatus::OutOfRange;
            self.skipped += d.step;
            return &self.last;
        }
        let bridged;
        let d = if self.skipped == 0.0 {
            d
        } else {
            let interval = self.skipped + d.step;
            self.skipped = 0.0;
            if interval <= MAX_BRIDGED_GAP * (1.0 + 1e-9) {
                bridged = p.at_step(interval);
                &bridged
            } else {
                self.differentiator = Differentiator::default();
                d
            }
        };
        let motion = self.differentiator.update(
            motor_angle,
            current_q,
            p.differentiator_bandwidth,
            d.substeps,
            d.substep,
        );
        let torque = p
            .torque_balance
            .force(motion.current, motion.speed, motion.acceleration);
        let (stiffness, (gain, innovation, mut status)) = if p.adaptive.adaptive() {
            if self.adaptation_frozen {
                self.adaptation
                    .forget_apply_in_free_travel(&d.stiffness, motion.angle);
            } else {
                self.adaptation.observe(
                    &p.adaptive,
                    &d.stiffness,
                    motion.angle,
                    motion.speed,
                    torque,
                    d.step,
                );
            }
            let curve = self.adaptation.curve(&d.stiffness);
            let sign = p.torque_balance.sign(motion.speed);
            let (q, r) = adaptive_noise(p, d, sign);
            let bu = curve.input_force(motor_angle);
            let z = self
                .adaptation
                .measurement(torque, &curve, motor_angle, motion.angle, sign);
            (
                bu + curve.a0 * self.last.stiffness,
                fuse_with(&mut self.filter, curve.a0, q, r, bu, z),
            )
        } else {
            (
                d.stiffness.force(motor_angle, self.last.stiffness),
                fuse_with(
                    &mut self.filter,
                    d.stiffness.a0,
                    p.process_noise * d.process_scale,
                    p.measurement_noise * d.measurement_scale,
                    d.stiffness.input_force(motor_angle),
                    torque,
                ),
            )
        };
        if !(self.filter.x[0].abs() <= p.force_limit && self.filter.p[0].is_finite()) {
            let restart = stiffness.clamp(-p.force_limit, p.force_limit);
            self.filter =
                KalmanFilter::new(Vector1::new(restart), Matrix1::new(p.initial_covariance));
            status = SampleStatus::Diverged;
        }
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

/// Q and R of the adaptive mode's filter for a sample whose torque model sign factor is `sign`
/// ([`TorqueBalanceParams::sign`](crate::torque_balance::TorqueBalanceParams::sign)) over the
/// step of `d` (the GA's objective calls it too, for the same bits).
#[inline]
pub fn adaptive_noise(p: &EstimatorParams, d: &Discretisation, sign: f64) -> (f64, f64) {
    (
        p.adaptive.adaptive_process_noise * d.process_scale,
        p.adaptive.measurement_noise(sign, d.measurement_scale),
    )
}

/// One step of the Kalman filter that fuses the two models, Eq. (15)-(21), at the reference
/// period: [`fuse_with`] with `A = a0`, Q and R of `p`. The GA's objective
/// (`calibration::tune` of the calibration crate) runs the filter through this function, so
/// that its estimate is bit for bit [`VirtualSensor::update`]'s.
#[inline]
pub fn fuse(
    filter: &mut KalmanFilter<U1>,
    p: &EstimatorParams,
    input_force: f64,
    torque: f64,
) -> (f64, f64, SampleStatus) {
    fuse_with(
        filter,
        p.stiffness.a0,
        p.process_noise,
        p.measurement_noise,
        input_force,
        torque,
    )
}

/// One step of the Kalman filter that fuses the two models, Eq. (15)-(21): the prediction with
/// `A = a0` and `B*u = input_force` (Eq. 20) and process noise `q` (Eq. 18), then the update
/// with `H = 1`, `z = torque` (Eq. 21) and measurement noise `r` (Eq. 17). Returns
/// `(K, innovation, status)`.
#[inline]
pub fn fuse_with(
    filter: &mut KalmanFilter<U1>,
    a0: f64,
    q: f64,
    r: f64,
    input_force: f64,
    torque: f64,
) -> (f64, f64, SampleStatus) {
    filter.predict(
        &Matrix1::new(a0),
        &Vector1::new(input_force),
        &Matrix1::new(q),
    );
    match filter.update(&Vector1::new(torque), &Matrix1::new(1.0), &Matrix1::new(r)) {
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
    fn bad_samples_leave_the_state_untouched_and_the_next_good_one_bridges_their_time() {
        // With a lag, so that Eq. (14) and Q are discretised for the gap too.
        let mut p = params();
        p.stiffness.a0 = 0.5;
        let ts = p.sample_period;
        let (mut clean, mut dirty) = (VirtualSensor::new(&p), VirtualSensor::new(&p));
        let mut gap = 0.0;
        for k in 0..100 {
            let (a, i) = (16.0 + 0.1 * k as f64, 2.0 + 0.01 * k as f64);
            // The clean sensor takes the sample after a gap as one long step.
            clean.step(&p, &p.at_step((gap + 1.0) * ts), a, i);
            dirty.update(&p, a, i);
            assert_eq!(dirty.skipped(), 0.0);
            gap = 0.0;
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
                    gap += 1.0;
                }
            }
            assert_eq!(clean.filter, dirty.filter);
            assert_eq!(clean.differentiator, dirty.differentiator);
        }
        assert_eq!(
            clean.estimate().clamp_force.to_bits(),
            dirty.estimate().clamp_force.to_bits()
        );
    }

    #[test]
    fn after_a_gap_beyond_the_bridge_the_motion_restarts_at_rest() {
        let p = params();
        let ts = p.sample_period;
        let mut s = VirtualSensor::new(&p);
        for k in 0..50 {
            s.update(&p, 16.0 + 0.02 * k as f64, 2.0);
        }
        assert!((s.speed_and_current().0 - 100.0).abs() < 1.0);
        let gap = (MAX_BRIDGED_GAP / ts).round() as usize;
        // A gap of MAX_BRIDGED_GAP with the sample after it is one step longer: restarted.
        for bridged in [gap - 1, gap] {
            let mut s = s.clone();
            for _ in 0..bridged {
                s.update(&p, f64::NAN, 2.0);
            }
            s.update(&p, 16.98 + 0.02 * (bridged + 1) as f64, 2.0);
            let speed = s.speed_and_current().0;
            if bridged < gap {
                assert!((speed - 100.0).abs() < 1.0, "{speed}");
            } else {
                assert_eq!(speed, 0.0);
            }
        }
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
        let mut a0 = d;
        for (value, text) in [
            (1.5, "stiffness_a0 = 1.5 must be in [0, 0.9999]"),
            (-3.0, "stiffness_a0 = -3 must be in [0, 0.9999]"),
            (1.0, "stiffness_a0 = 1 must be in [0, 0.9999]"),
        ] {
            a0.stiffness.a0 = value;
            assert_eq!(message(a0), text);
        }
        let mut contact = d;
        contact.stiffness.contact_angle = -1e6;
        assert_eq!(
            message(contact),
            "contact_angle = -1e6 must be in [-1e3, 1e3]"
        );
        let mut detection = d;
        detection.fault.detection = 2;
        assert_eq!(message(detection), "fault_detection = 2 must be in [0, 1]");
        let mut a1 = d;
        a1.stiffness.a1 = -100.0;
        assert_eq!(message(a1), "stiffness_a1 = -100 must be in [0, 1e6]");
        assert_eq!(
            message(EstimatorParams {
                sample_period: 1e-12,
                ..d
            }),
            "sample_period = 1e-12 must be in [1e-5, 1]"
        );
        assert_eq!(
            message(EstimatorParams {
                angle_limit: 10.0,
                ..d
            }),
            "angle_limit = 10 must be > contact_angle = 16.375"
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
            "current_limit = 0 must be in (0, 1e4]"
        );
    }

    #[test]
    fn a_step_a_rounding_error_off_the_reference_period_is_the_reference_period() {
        let p = EstimatorParams::DOCUMENTED;
        let ts = p.sample_period;
        for (given, taken) in [
            (ts * (1.0 + 4e-16), ts),
            (ts * (1.0 - 4e-16), ts),
            (5.0 * ts * (1.0 + 1e-12), 5.0 * ts),
            (ts / 4.0 * (1.0 - 1e-12), ts / 4.0),
            (1.5 * ts, 1.5 * ts),
            (ts * (1.0 + 1e-6), ts * (1.0 + 1e-6)),
        ] {
            assert_eq!(p.at_step(given).step.to_bits(), taken.to_bits(), "{given}");
        }
        assert_eq!(p.at_step(ts), p.at_step(ts * (1.0 + 4e-16)));
        let d = p.at_step(1e-3);
        assert_eq!((d.substeps, d.substep), (5, ts));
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
