//! The adaptive mode (`estimator_mode = 1`, beyond the method): the contact point and a scale of
//! the stiffness curve tracked online, so that Eq. (14) follows encoder zero errors, pad wear and
//! the caliper's temperature, the torque model's friction half-band tracked and its delay
//! compensated, and the torque model weighted less at standstill.
//!
//! # Observation: the apply/release principle over a cycle
//! The brake's force curve is taken as the calibrated curve `f` of Eq. (14) scaled and shifted,
//! `F = s f(th - c)`. The torque balance model (Eq. 8-10) measures the force with a friction
//! error of the sign of the motion: `z = F + e` applying, `z = F - e` releasing (the part of the
//! apply/release band the calibrated friction term misses). In motion (`|w| >=`
//! [`MOTION_SPEED`]), each sample adds its time `h` to one of [`BINS`] bins of the motor angle
//! ([`BIN_WIDTH`] wide, the first [`BINS_BELOW_CONTACT`] below the calibrated contact), one set of
//! sums per direction: time, time x angle, time x force. The angle is the differentiator's
//! low-pass of the encoder, which delays it as the torque model is delayed. A bin seen in both
//! directions for [`MIN_DWELL`] each gives the point `(th_b, z_b)`, the mean of its apply mean
//! and its release mean: their friction errors cancel with equal weight, whatever the time spent
//! in either direction (Eq. 10 per bin). The sums forget exponentially with the time constant
//! `adaptation_time_constant`.
//!
//! # Estimation
//! The torque model does not see `f` itself (viscous friction in the fast gap closing, load
//! effects): the calibration identifies its own view of the nominal curve, `b0 + g(x)`
//! (`torque_curve_b*`), and every [`PERIOD`], once at least [`MIN_POINTS`] points exist, (s, c)
//! of `z = b0 + s g(th - c)` are fitted by Gauss-Newton (three iterations from the last
//! estimate, weights `2 w_a w_r / (w_a + w_r)`, a prior of weight `adaptation_prior` toward s =
//! 1, c = contact_angle), and clamped to [`SCALE_RANGE`] and `contact_angle +-`
//! [`SHIFT_LIMIT`]. Until the first fit (the first apply/release cycles), the calibrated curve
//! (s = 1, c = contact_angle).
//!
//! # The apply's own contact
//! A knock-back opens the gap for one apply, too short for the bins: each apply from free
//! travel ([`FREE_TRAVEL`]) places its own contact from its applying samples until its first
//! reversal ([`TOUCH_FORCE`], [`TOUCH_PRIOR`]); beyond [`TOUCH_THRESHOLD`] later than the
//! adapted contact, Eq. (14) runs on it and the bins take the apply's samples relative to it,
//! those before the placement moved to it.
//!
//! # Fusion
//! The method's filter (Eq. 15-21) on the adapted curve, `B u = s (a3 x^3 + a2 x^2 + a1 x)`,
//! `x = max(th - c, 0)`, measuring the torque model as Eq. (10) sees it online
//! ([`Adaptation::measurement`]): carried from the differentiator's delayed angle to the
//! encoder's by that curve, less the half-band of apply and release the bins measure. Its own Q
//! and R (`adaptive_process_noise`, `adaptive_measurement_noise`, discretised for the step as
//! the method's, [`Discretisation`](crate::estimator::Discretisation)), R multiplied by
//! `1 + (standstill_noise_ratio - 1)(1 - |sigma|)`, `sigma = clamp(w / standstill_speed, -1, 1)`:
//! at standstill the torque model reports the middle of the stiction band, which says nothing
//! about where in the band the resting screw is.
//!
//! # The friction half-band
//! Every [`PERIOD`], the half-difference of the apply mean and the release mean of each point,
//! brought to one angle along the adapted curve, `d_b`, is fitted as `e0 + e1 z_b /`
//! [`PRIOR_FORCE`] (weighted least squares, a prior of weight `adaptation_prior` toward 0,
//! clamped to [`FRICTION_LIMIT`]). It is what the torque model's friction term of Eq. (9)
//! misses, plus the caliper's own apply/release hysteresis; subtracting it with the sign of the
//! motion leaves the apply/release mean of Eq. (10), however the friction has drifted since the
//! calibration.
//!
//! Per step: one bin update, on an apply's placing samples four Newton steps on the torque
//! curve, once per apply a move of at most [`BINS`] sums, and every [`PERIOD`] a decay of the
//! bins and two fits of at most [`BINS`] points, fixed-size nalgebra only, no allocation.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::estimator::Num;
use crate::stiffness::StiffnessParams;

/// Number of angle bins.
pub const BINS: usize = 32;
/// Width of a bin [rad of motor angle].
pub const BIN_WIDTH: f64 = 0.75;
/// Bins below the calibrated contact angle: the first bin starts `BINS_BELOW_CONTACT *
/// BIN_WIDTH` (4.5 rad) below it, the last ends 19.5 rad above it.
pub const BINS_BELOW_CONTACT: f64 = 6.0;
/// Bins seen in both directions a fit needs.
pub const MIN_POINTS: usize = 4;
/// Gauss-Newton iterations per fit.
const ITERATIONS: usize = 3;
/// Speed from which a sample counts as motion for the bins [rad/s] (the torque model's own
/// `standstill_speed` may span the whole speed range).
pub const MOTION_SPEED: f64 = 5.0;
/// Time a bin must have seen each direction to give a point [s].
pub const MIN_DWELL: f64 = 2e-3;
/// Time between two fits [s].
pub const PERIOD: f64 = 0.01;
/// Largest |c - contact_angle| [rad].
pub const SHIFT_LIMIT: f64 = 3.0;
/// The sensitivities of the prior's point, `d z / d s` [N] and `d z / d c` [N/rad]: a mid-range
/// force and stiffness.
pub const PRIOR_FORCE: f64 = 5000.0;
pub const PRIOR_SLOPE: f64 = 1000.0;
/// Range of the stiffness scale s.
pub const SCALE_RANGE: (f64, f64) = (0.5, 2.0);
/// Largest |e0| and |e1| of the friction half-band [N].
pub const FRICTION_LIMIT: f64 = PRIOR_FORCE;
/// This far below the adapted contact angle, or half that angle if less, the pads are off the
/// disc [rad]: the next apply places its own contact.
pub const FREE_TRAVEL: f64 = 6.0;
/// The range of `s g(x)`, the torque model less the half-band and `torque_curve_b0`, whose
/// applying samples place the apply's contact [N]: from where the pads bear (from 1.5 kN, a
/// knock-back apply read the calibrated curve longer: 334.4 N against 180.3 N on `city` with a
/// knock-back at every release).
pub const TOUCH_FORCE: (f64, f64) = (500.0, 6000.0);
/// The weight of the adapted contact in deciding whether an apply has its own, in seconds of
/// samples of [`PRIOR_SLOPE`] [s]: a few first samples decide nothing.
pub const TOUCH_PRIOR: f64 = 0.003;
/// An apply whose placed contact lies more than this beyond the adapted one runs on its own
/// contact [rad]: beyond the pads' scatter from apply to apply (+-15 um, about +-0.8 rad). Only
/// beyond: a contact earlier by as much is what the torque model's own errors read (friction
/// above the calibrated; its bias in fast applies, per sample -1 to -4 rad at 150-450 rad/s;
/// placed both ways, friction_scale 2 doubled the adaptive mode's RMSE on `stepwise`), and the
/// drift that moves it earlier (heat) is slow, the bins' to follow.
pub const TOUCH_THRESHOLD: f64 = 1.5;
/// Largest shift of an apply's contact [rad] (a 0.3 mm knock-back is about 16 rad).
pub const TOUCH_LIMIT: f64 = 30.0;
/// Newton iterations of the torque curve's inverse, and the relative residual a sample's must
/// be within to place.
const INVERSE_ITERATIONS: usize = 4;
const INVERSE_TOLERANCE: f64 = 0.01;

/// The bounds `(min, max)` of the adaptive parameters (see [`crate::estimator::bounds`]).
pub mod bounds {
    use crate::estimator::bounds::Bounds;

    const POSITIVE: Option<f64> = Some(f64::MIN_POSITIVE);

    /// `estimator_mode`: 0 = the method, 1 = adaptive.
    pub const MODE: (i32, i32) = (0, 1);
    /// Q and R of the adaptive fusion [N^2].
    pub const PROCESS_NOISE: Bounds = (Some(0.0), None);
    pub const MEASUREMENT_NOISE: Bounds = (POSITIVE, None);
    /// [1]: at standstill R is at least R in motion.
    pub const STANDSTILL_NOISE_RATIO: Bounds = (Some(1.0), Some(1e9));
    /// [s].
    pub const TIME_CONSTANT: Bounds = (Some(1e-3), Some(1e5));
    /// The torque curve: the ranges of Eq. (14)'s constants, and an offset [N].
    pub const CURVE_B3: Bounds = crate::estimator::bounds::STIFFNESS_A3;
    pub const CURVE_B2: Bounds = crate::estimator::bounds::STIFFNESS_A2;
    pub const CURVE_B1: Bounds = crate::estimator::bounds::STIFFNESS_A1;
    pub const CURVE_B0: Bounds = (Some(-1e5), Some(1e5));
    /// [s].
    pub const PRIOR: Bounds = (Some(0.0), Some(1e3));
}

/// The constants of the adaptive mode; field names are the FMU's parameter names.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveParams {
    /// `estimator_mode`: 0 = the method, 1 = adaptive.
    pub estimator_mode: u32,
    /// Q of the adaptive fusion at the reference period [N^2].
    pub adaptive_process_noise: f64,
    /// R of the adaptive fusion in motion at the reference period [N^2].
    pub adaptive_measurement_noise: f64,
    /// R at standstill over R in motion [1].
    pub standstill_noise_ratio: f64,
    /// Forgetting time constant of the bins [s].
    pub adaptation_time_constant: f64,
    /// The torque model's apply/release mean over the angle past the calibrated contact on the
    /// calibration recording, `b0 + g(x)`, `g(x) = b3 x^3 + b2 x^2 + b1 x` for `x > 0` (0
    /// below): what the adaptation fits `z = b0 + s g(th - c)` to ([N/rad^3], [N/rad^2],
    /// [N/rad], [N]).
    pub torque_curve_b3: f64,
    pub torque_curve_b2: f64,
    pub torque_curve_b1: f64,
    pub torque_curve_b0: f64,
    /// Weight of the calibrated curve (s = 1, c = contact_angle) in the fit, as seconds of bin
    /// time of a point of [`PRIOR_FORCE`] and [`PRIOR_SLOPE`] [s].
    pub adaptation_prior: f64,
}

impl AdaptiveParams {
    /// The documented defaults: the method's mode, an untuned adaptive filter, the torque
    /// curve the documented stiffness curve.
    pub const DOCUMENTED: AdaptiveParams = AdaptiveParams {
        estimator_mode: 0,
        adaptive_process_noise: 1.0,
        adaptive_measurement_noise: 1.0,
        standstill_noise_ratio: 1.0,
        adaptation_time_constant: 20.0,
        torque_curve_b3: 1.27,
        torque_curve_b2: 1.36,
        torque_curve_b1: 147.8,
        torque_curve_b0: 0.0,
        adaptation_prior: 0.1,
    };

    /// Whether the adaptive mode is selected.
    #[inline]
    pub fn adaptive(&self) -> bool {
        self.estimator_mode == 1
    }

    /// Every real parameter by its FMU variable name, with its value and its bounds.
    pub fn table(&self) -> [(&'static str, f64, crate::estimator::bounds::Bounds); 9] {
        [
            (
                "adaptive_process_noise",
                self.adaptive_process_noise,
                bounds::PROCESS_NOISE,
            ),
            (
                "adaptive_measurement_noise",
                self.adaptive_measurement_noise,
                bounds::MEASUREMENT_NOISE,
            ),
            (
                "standstill_noise_ratio",
                self.standstill_noise_ratio,
                bounds::STANDSTILL_NOISE_RATIO,
            ),
            (
                "adaptation_time_constant",
                self.adaptation_time_constant,
                bounds::TIME_CONSTANT,
            ),
            ("torque_curve_b3", self.torque_curve_b3, bounds::CURVE_B3),
            ("torque_curve_b2", self.torque_curve_b2, bounds::CURVE_B2),
            ("torque_curve_b1", self.torque_curve_b1, bounds::CURVE_B1),
            ("torque_curve_b0", self.torque_curve_b0, bounds::CURVE_B0),
            ("adaptation_prior", self.adaptation_prior, bounds::PRIOR),
        ]
    }

    /// `g(x)` and `g'(x)` of the torque curve without `b0` (0 for `x <= 0`).
    #[inline]
    pub fn torque_curve(&self, x: f64) -> (f64, f64) {
        if x > 0.0 {
            let (b3, b2, b1) = (
                self.torque_curve_b3,
                self.torque_curve_b2,
                self.torque_curve_b1,
            );
            (
                ((b3 * x + b2) * x + b1) * x,
                (3.0 * b3 * x + 2.0 * b2) * x + b1,
            )
        } else {
            (0.0, 0.0)
        }
    }

    /// The measurement noise of a sample whose torque model sign factor is `sign`
    /// ([`sign`](crate::torque_balance::TorqueBalanceParams::sign)), for a step whose method R
    /// factor is `measurement_scale`.
    #[inline]
    pub fn measurement_noise(&self, sign: f64, measurement_scale: f64) -> f64 {
        let standstill = 1.0 - sign.abs();
        self.adaptive_measurement_noise
            * (1.0 + (self.standstill_noise_ratio - 1.0) * standstill)
            * measurement_scale
    }
}

impl Default for AdaptiveParams {
    fn default() -> Self {
        AdaptiveParams::DOCUMENTED
    }
}

/// One bin: per direction (apply, release) the sums of time, time x angle, time x force.
type Bin = [f64; 6];

/// The bin of the angle `angle` [rad], if any.
fn bin_of(calibrated: &StiffnessParams, angle: f64) -> Option<usize> {
    let first = calibrated.contact_angle - BINS_BELOW_CONTACT * BIN_WIDTH;
    let b = ((angle - first) / BIN_WIDTH).floor();
    (0.0..BINS as f64).contains(&b).then_some(b as usize)
}

/// A bin seen in both directions for [`MIN_DWELL`] each.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// The mean of the apply and the release mean angle [rad].
    pub angle: f64,
    /// The mean of the apply and the release mean force [N].
    pub force: f64,
    /// Half the apply mean force less the release mean force [N].
    pub half_band: f64,
    /// Half the apply mean angle less the release mean angle [rad].
    pub half_span: f64,
    /// `2 W_a W_r / (W_a + W_r)` [s].
    pub weight: f64,
}

/// The state of the adaptation: the bins and the current estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adaptation {
    bins: [Bin; BINS],
    /// Time since the last fit [s].
    since_fit: f64,
    /// The stiffness scale s [1].
    scale: f64,
    /// The contact shift c - contact_angle [rad].
    shift: f64,
    /// The friction half-band `(e0, e1)` [N].
    friction: (f64, f64),
    /// The current apply's own contact.
    touch: Touch,
}

/// The contact of the current apply (its touch point), placed by its applying samples from free
/// travel to its first reversal: a knock-back opens the gap for one apply, too short for the
/// bins.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Touch {
    /// Its shift from the adapted contact angle c: 0, or beyond [`TOUCH_THRESHOLD`] [rad].
    shift: f64,
    /// `sum h (s g')^2` [N^2 s/rad^2] and `sum h (s g')^2 d` [N^2 s/rad] of its samples.
    weight: f64,
    moment: f64,
    /// Whether the apply is placing it (no reversal since free travel).
    open: bool,
    /// The apply sums (time, time x angle, time x force) its samples added to each bin while
    /// it was not placed: moved to its shift once it is.
    unplaced: [[f64; 3]; BINS],
}

impl Default for Adaptation {
    fn default() -> Self {
        Adaptation {
            bins: [[0.0; 6]; BINS],
            since_fit: 0.0,
            scale: 1.0,
            shift: 0.0,
            friction: (0.0, 0.0),
            touch: Touch::default(),
        }
    }
}

/// Why [`Adaptation::check`] refused a state.
#[derive(Clone, Debug, PartialEq, Error)]
#[error("adaptation state {quantity} = {} is not finite or out of its range", Num(*.value))]
pub struct AdaptationError {
    pub quantity: &'static str,
    pub value: f64,
}

impl Adaptation {
    /// The stiffness scale s [1].
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// The contact angle c of the adapted curve [rad].
    pub fn contact_angle(&self, calibrated: &StiffnessParams) -> f64 {
        calibrated.contact_angle + self.shift + self.touch.shift
    }

    /// The friction half-band at the force `force` [N].
    #[inline]
    pub fn half_band(&self, force: f64) -> f64 {
        self.friction.0 + self.friction.1 * force.max(0.0) / PRIOR_FORCE
    }

    /// The adaptive filter's measurement z: the torque model `torque`, a force at the
    /// differentiator's low-passed angle `filtered_angle` (delayed as that angle is), carried
    /// to the encoder's `motor_angle` along `curve`, `z_c = torque + B u(th) - B u(th_f)`, less
    /// the friction half-band with the torque model's sign factor `sign` of the motion
    /// ([`sign`](crate::torque_balance::TorqueBalanceParams::sign)), `z_c - sign (e0 + e1 z_c /
    /// PRIOR_FORCE)`. The delay, about `2/w_c`, otherwise reads as an error of the sign of the
    /// force rate, as large as the friction error in fast applies and releases; the stiffness
    /// model has no such delay.
    #[inline]
    pub fn measurement(
        &self,
        torque: f64,
        curve: &StiffnessParams,
        motor_angle: f64,
        filtered_angle: f64,
        sign: f64,
    ) -> f64 {
        let z = torque + (curve.input_force(motor_angle) - curve.input_force(filtered_angle));
        z - sign * self.half_band(z)
    }

    /// Eq. (14) on the adapted curve: `calibrated` (for the step) scaled and shifted.
    #[inline]
    pub fn curve(&self, calibrated: &StiffnessParams) -> StiffnessParams {
        StiffnessParams {
            a3: self.scale * calibrated.a3,
            a2: self.scale * calibrated.a2,
            a1: self.scale * calibrated.a1,
            a0: calibrated.a0,
            contact_angle: calibrated.contact_angle + self.shift + self.touch.shift,
        }
    }

    /// Adds one sample of `step` seconds: the differentiator's filtered angle and speed, and the
    /// torque model's force; places the apply's contact; bins the sample at the angle less the
    /// apply's shift; then fits if a [`PERIOD`] has passed.
    pub fn observe(
        &mut self,
        p: &AdaptiveParams,
        calibrated: &StiffnessParams,
        angle: f64,
        speed: f64,
        force: f64,
        step: f64,
    ) {
        let unplaced = self.touch.shift == 0.0;
        self.place_touch(p, calibrated, angle, speed, force, step);
        if unplaced && self.touch.shift != 0.0 {
            self.move_unplaced(calibrated);
        }
        let angle = angle - self.touch.shift;
        if speed.abs() >= MOTION_SPEED {
            if let Some(b) = bin_of(calibrated, angle) {
                let sums = [step, step * angle, step * force];
                let d = if speed > 0.0 { 0 } else { 3 };
                for (bin, v) in self.bins[b][d..d + 3].iter_mut().zip(sums) {
                    *bin += v;
                }
                let t = &mut self.touch;
                if t.open && t.shift == 0.0 && speed > 0.0 {
                    for (u, v) in t.unplaced[b].iter_mut().zip(sums) {
                        *u += v;
                    }
                }
            }
        }
        self.since_fit += step;
        if self.since_fit >= PERIOD {
            let decay = (-self.since_fit / p.adaptation_time_constant).exp();
            for v in self.bins.iter_mut().flatten() {
                *v *= decay;
            }
            for v in self.touch.unplaced.iter_mut().flatten() {
                *v *= decay;
            }
            self.since_fit = 0.0;
            self.fit(p, calibrated);
        }
    }

    /// The current apply's contact: reset in free travel ([`FREE_TRAVEL`]); applying, until
    /// the first reversal, each sample whose `s g(x)` is in [`TOUCH_FORCE`] (`x` from the
    /// torque model less the half-band, `b0 + s g(x)`) gives `d = (th_f - c) - x`; their mean
    /// weighted by `h (s g'(x))^2` is the apply's shift once that mean with [`TOUCH_PRIOR`]
    /// toward 0 is beyond [`TOUCH_THRESHOLD`] (the gap opened).
    fn place_touch(
        &mut self,
        p: &AdaptiveParams,
        calibrated: &StiffnessParams,
        angle: f64,
        speed: f64,
        force: f64,
        step: f64,
    ) {
        if self.forget_apply_in_free_travel(calibrated, angle) {
            return;
        }
        let x = angle - (calibrated.contact_angle + self.shift);
        if speed <= -MOTION_SPEED {
            self.touch.open = false;
        }
        let y = (force - self.half_band(force) - p.torque_curve_b0) / self.scale;
        if !(self.touch.open
            && speed >= MOTION_SPEED
            && (TOUCH_FORCE.0..=TOUCH_FORCE.1).contains(&(self.scale * y)))
        {
            return;
        }
        // From above (on a convex curve, g(x) >= b1 x bounds x by y / b1), Newton converges
        // without overshoot.
        let guess = x - self.touch.shift;
        let mut on_curve = if p.torque_curve_b1 > 0.0 {
            guess.min(y / p.torque_curve_b1)
        } else {
            guess
        }
        .max(0.0);
        for _ in 0..INVERSE_ITERATIONS {
            let (g, slope) = p.torque_curve(on_curve);
            if slope.is_nan() || slope <= 0.0 {
                return;
            }
            on_curve = (on_curve - (g - y) / slope).max(0.0);
        }
        let (g, slope) = p.torque_curve(on_curve);
        if g.is_nan() || (g - y).abs() > INVERSE_TOLERANCE * y {
            return;
        }
        let slope = self.scale * slope;
        let w = step * slope * slope;
        if !(w.is_finite() && w > 0.0) {
            return;
        }
        let t = &mut self.touch;
        t.weight += w;
        t.moment += w * (x - on_curve);
        let shrunk = t.moment / (t.weight + TOUCH_PRIOR * PRIOR_SLOPE * PRIOR_SLOPE);
        t.shift = if shrunk > TOUCH_THRESHOLD {
            (t.moment / t.weight).min(TOUCH_LIMIT)
        } else {
            0.0
        };
    }

    /// Forgets the current apply's contact if the filtered angle `angle` is in free travel
    /// ([`FREE_TRAVEL`]), so that the next apply places its own; returns whether it is. Called
    /// also while the adaptation is frozen (a sensor fault): no placement outlives its apply.
    pub fn forget_apply_in_free_travel(
        &mut self,
        calibrated: &StiffnessParams,
        angle: f64,
    ) -> bool {
        let c = calibrated.contact_angle + self.shift;
        let free = angle < c - FREE_TRAVEL.min(0.5 * c);
        if free {
            self.touch = Touch {
                open: true,
                ..Touch::default()
            };
        }
        free
    }

    /// Moves the apply sums the current apply added while not placed to its shift.
    fn move_unplaced(&mut self, calibrated: &StiffnessParams) {
        let shift = self.touch.shift;
        for (b, sums) in std::mem::take(&mut self.touch.unplaced)
            .into_iter()
            .enumerate()
        {
            if sums[0] > 0.0 {
                for (bin, v) in self.bins[b][..3].iter_mut().zip(sums) {
                    *bin -= v;
                }
                if let Some(to) = bin_of(calibrated, sums[1] / sums[0] - shift) {
                    let moved = [sums[0], sums[1] - shift * sums[0], sums[2]];
                    for (bin, v) in self.bins[to][..3].iter_mut().zip(moved) {
                        *bin += v;
                    }
                }
            }
        }
    }

    /// The points of the bins seen in both directions; returns their number.
    pub fn points(&self, points: &mut [Point; BINS]) -> usize {
        let mut n = 0;
        for bin in &self.bins {
            let (wa, wr) = (bin[0], bin[3]);
            if wa >= MIN_DWELL && wr >= MIN_DWELL && wa > 0.0 && wr > 0.0 {
                let (apply, release) = (bin[2] / wa, bin[5] / wr);
                points[n] = Point {
                    angle: 0.5 * (bin[1] / wa + bin[4] / wr),
                    force: 0.5 * (apply + release),
                    half_band: 0.5 * (apply - release),
                    half_span: 0.5 * (bin[1] / wa - bin[4] / wr),
                    weight: 2.0 * wa * wr / (wa + wr),
                };
                n += 1;
            }
        }
        n
    }

    /// The curve (Gauss-Newton from the current estimate) and the friction half-band (linear
    /// least squares) on the bins seen in both directions.
    fn fit(&mut self, p: &AdaptiveParams, calibrated: &StiffnessParams) {
        let mut points = [Point::default(); BINS];
        let n = self.points(&mut points);
        if n < MIN_POINTS {
            return;
        }
        let points = &points[..n];
        self.fit_curve(p, calibrated, points);
        self.fit_friction(p, calibrated, points);
    }

    /// Gauss-Newton for `(s, c)` of `z_b = b0 + s g(th_b - c)`, from the current estimate.
    fn fit_curve(&mut self, p: &AdaptiveParams, calibrated: &StiffnessParams, points: &[Point]) {
        let c0 = calibrated.contact_angle;
        let (mut s, mut c) = (self.scale, c0 + self.shift);
        for _ in 0..ITERATIONS {
            let (w0, ws, wc) = (
                p.adaptation_prior,
                PRIOR_FORCE * PRIOR_FORCE,
                PRIOR_SLOPE * PRIOR_SLOPE,
            );
            let mut a = Matrix2::new(w0 * ws, 0.0, 0.0, w0 * wc);
            let mut g = Vector2::new(w0 * ws * (1.0 - s), w0 * wc * (c0 - c));
            for point in points {
                let (f, slope) = p.torque_curve(point.angle - c);
                let j = Vector2::new(f, -s * slope);
                a += point.weight * j * j.transpose();
                g += point.weight * (point.force - p.torque_curve_b0 - s * f) * j;
            }
            let Some(delta) = a.try_inverse().map(|inv| inv * g) else {
                break;
            };
            if !(delta[0].is_finite() && delta[1].is_finite()) {
                break;
            }
            s = (s + delta[0]).clamp(SCALE_RANGE.0, SCALE_RANGE.1);
            c = (c + delta[1]).clamp(c0 - SHIFT_LIMIT, c0 + SHIFT_LIMIT);
        }
        self.scale = s;
        self.shift = c - c0;
    }

    /// `(e0, e1)` of `d_b = e0 + e1 z_b / PRIOR_FORCE`, with the prior toward 0; `d_b` the
    /// half-band at one angle, the apply and release means brought together along the curve.
    fn fit_friction(&mut self, p: &AdaptiveParams, calibrated: &StiffnessParams, points: &[Point]) {
        let c = calibrated.contact_angle + self.shift;
        let mut a = Matrix2::identity() * p.adaptation_prior;
        let mut g = Vector2::zeros();
        for point in points {
            let slope = self.scale * p.torque_curve(point.angle - c).1;
            let d = point.half_band - slope * point.half_span;
            let j = Vector2::new(1.0, point.force.max(0.0) / PRIOR_FORCE);
            a += point.weight * j * j.transpose();
            g += point.weight * d * j;
        }
        if let Some(e) = a.try_inverse().map(|inv| inv * g) {
            if e[0].is_finite() && e[1].is_finite() {
                let limit = |v: f64| v.clamp(-FRICTION_LIMIT, FRICTION_LIMIT);
                self.friction = (limit(e[0]), limit(e[1]));
            }
        }
    }

    /// Whether this state could have come from [`Adaptation::observe`].
    ///
    /// # Errors
    /// The first quantity that could not, named.
    pub fn check(&self) -> Result<(), AdaptationError> {
        let bad = |quantity, value| Err(AdaptationError { quantity, value });
        if let Some(&v) = self.bins.iter().flatten().find(|v| !v.is_finite()) {
            return bad("bins", v);
        }
        if !(0.0..=PERIOD).contains(&self.since_fit) {
            return bad("since_fit", self.since_fit);
        }
        if !(SCALE_RANGE.0..=SCALE_RANGE.1).contains(&self.scale) {
            return bad("stiffness_scale", self.scale);
        }
        if !(-SHIFT_LIMIT..=SHIFT_LIMIT).contains(&self.shift) {
            return bad("contact_shift", self.shift);
        }
        let t = &self.touch;
        if !(t.shift == 0.0 || (TOUCH_THRESHOLD..=TOUCH_LIMIT).contains(&t.shift)) {
            return bad("apply_contact_shift", t.shift);
        }
        if !(t.weight >= 0.0 && t.weight.is_finite()) {
            return bad("apply_contact_weight", t.weight);
        }
        if !t.moment.is_finite() {
            return bad("apply_contact_moment", t.moment);
        }
        if let Some(&v) = t.unplaced.iter().flatten().find(|v| !v.is_finite()) {
            return bad("apply_unplaced_sums", v);
        }
        for (quantity, value) in [
            ("friction_e0", self.friction.0),
            ("friction_e1", self.friction.1),
        ] {
            if !(-FRICTION_LIMIT..=FRICTION_LIMIT).contains(&value) {
                return bad(quantity, value);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CURVE: StiffnessParams = StiffnessParams {
        a3: 4.9,
        a2: -62.7,
        a1: 558.0,
        a0: 0.0,
        contact_angle: 18.8,
    };

    /// The torque curve the curve itself.
    fn params() -> AdaptiveParams {
        AdaptiveParams {
            torque_curve_b3: CURVE.a3,
            torque_curve_b2: CURVE.a2,
            torque_curve_b1: CURVE.a1,
            adaptation_time_constant: 2.0,
            adaptation_prior: 0.0,
            ..AdaptiveParams::DOCUMENTED
        }
    }

    /// Triangle cycles over the whole curve of a brake `s f(th - c)`, the torque model's friction
    /// error `+- e` with the sign of the motion and more time spent releasing than applying.
    fn cycles(adaptation: &mut Adaptation, p: &AdaptiveParams, s: f64, c: f64, e: f64, t: f64) {
        let h = 2e-4;
        let truth = StiffnessParams {
            a3: s * CURVE.a3,
            a2: s * CURVE.a2,
            a1: s * CURVE.a1,
            a0: 0.0,
            contact_angle: c,
        };
        let (lo, hi) = (CURVE.contact_angle - 3.0, CURVE.contact_angle + 14.0);
        let (apply, release) = (1.0, 1.7);
        for k in 0..(t / h) as usize {
            let phase = (k as f64 * h) % (apply + release);
            let (angle, speed) = if phase < apply {
                (lo + (hi - lo) * phase / apply, (hi - lo) / apply)
            } else {
                (
                    hi - (hi - lo) * (phase - apply) / release,
                    -(hi - lo) / release,
                )
            };
            let force = truth.input_force(angle) + e * speed.signum();
            adaptation.observe(p, &CURVE, angle, speed, force, h);
        }
    }

    #[test]
    fn a_scaled_and_shifted_curve_is_found_and_the_friction_cancels() {
        let p = params();
        let mut a = Adaptation::default();
        assert_eq!(a.curve(&CURVE), CURVE);
        cycles(&mut a, &p, 1.2, CURVE.contact_angle - 1.5, 300.0, 20.0);
        assert!((a.scale() - 1.2).abs() < 5e-3, "{}", a.scale());
        assert!((a.contact_angle(&CURVE) - (CURVE.contact_angle - 1.5)).abs() < 0.02);
        // The friction error is the whole half-band here (the brake has no hysteresis of its own).
        for force in [0.0, 5000.0, 10_000.0] {
            assert!(
                (a.half_band(force) - 300.0).abs() < 1.0,
                "{}",
                a.half_band(force)
            );
        }
        a.check().unwrap();
        // Clamped to the documented ranges.
        cycles(&mut a, &p, 3.0, CURVE.contact_angle + 1.0, 0.0, 20.0);
        assert_eq!(a.scale(), SCALE_RANGE.1);
    }

    #[test]
    fn the_measurement_is_the_torque_model_at_the_encoder_less_the_half_band() {
        let p = params();
        let mut a = Adaptation::default();
        cycles(&mut a, &p, 1.0, CURVE.contact_angle, 300.0, 20.0);
        let (angle, torque) = (CURVE.contact_angle + 10.0, 4000.0);
        let carried = torque + CURVE.input_force(angle) - CURVE.input_force(angle - 0.1);
        let z = |sign| a.measurement(torque, &CURVE, angle, angle - 0.1, sign);
        // At rest the sign of the motion is undefined and no half-band is taken off (Eq. 10).
        assert_eq!(z(0.0), carried);
        assert!((z(1.0) - (carried - 300.0)).abs() < 1.0, "{}", z(1.0));
        assert!((z(-1.0) - (carried + 300.0)).abs() < 1.0, "{}", z(-1.0));
        assert!((z(0.5) - (carried - 150.0)).abs() < 1.0, "{}", z(0.5));
    }

    #[test]
    fn without_both_directions_the_calibrated_curve_stays() {
        let p = params();
        let mut a = Adaptation::default();
        for k in 0..50_000 {
            let angle = CURVE.contact_angle + 1e-4 * f64::from(k);
            a.observe(
                &p,
                &CURVE,
                angle,
                30.0,
                2.0 * CURVE.input_force(angle),
                2e-4,
            );
        }
        assert_eq!(
            (a.scale(), a.contact_angle(&CURVE), a.half_band(5000.0)),
            (1.0, CURVE.contact_angle, 0.0)
        );
    }

    /// One apply from free travel to 22 rad past the adapted contact and back at 50 rad/s on a
    /// brake whose contact is `contact`, the torque model reading its force plus `e` applying;
    /// the adapted contact angle, the brake's force and the apply's shift at every applying
    /// sample.
    fn stroke(
        a: &mut Adaptation,
        p: &AdaptiveParams,
        contact: f64,
        e: f64,
    ) -> Vec<(f64, f64, f64)> {
        let (h, speed) = (2e-4, 50.0);
        let (lo, hi) = (CURVE.contact_angle - 8.0, CURVE.contact_angle + 22.0);
        let n = ((hi - lo) / (speed * h)) as usize;
        let force = |angle: f64| CURVE.input_force(angle - (contact - CURVE.contact_angle));
        let mut placed = Vec::new();
        for k in 0..n {
            let angle = lo + speed * h * k as f64;
            a.observe(p, &CURVE, angle, speed, force(angle) + e, h);
            placed.push((a.contact_angle(&CURVE), force(angle), a.touch.shift));
        }
        for k in 0..n {
            let angle = hi - speed * h * k as f64;
            a.observe(p, &CURVE, angle, -speed, force(angle) - e, h);
        }
        placed
    }

    #[test]
    fn a_knock_back_is_placed_within_its_apply_and_forgotten_forget_apply_in_free_travel() {
        let p = params();
        let mut a = Adaptation::default();
        let c = CURVE.contact_angle;
        let placed = stroke(&mut a, &p, c + 10.0, 0.0);
        let (top, _, _) = *placed.last().unwrap();
        assert!((top - (c + 10.0)).abs() < 0.5, "{top}");
        // Placed before the force reaches 1 kN.
        let at_1kn = placed.iter().find(|(_, f, _)| *f >= 1000.0).unwrap().0;
        assert!(at_1kn > c + TOUCH_THRESHOLD, "{at_1kn}");
        // Back in free travel the next apply starts from the adapted contact; the one apply did
        // not move the adapted curve nor the half-band (its samples, those before the placement
        // moved, were binned on its own contact; without the move: a scale of 0.67 and a
        // half-band of -1.5 kN).
        assert_eq!(a.touch.shift, 0.0);
        assert!(a.shift.abs() < 0.02, "{}", a.shift);
        assert!((a.scale() - 1.0).abs() < 0.01, "{}", a.scale());
        assert!(a.half_band(5000.0).abs() < 20.0, "{}", a.half_band(5000.0));
        let again = stroke(&mut a, &p, c, 0.0);
        assert!(again.iter().all(|&(_, _, shift)| shift == 0.0));
        // The next knock-back is placed again; free travel forgets it, also with the
        // adaptation frozen (a sensor fault), which observes nothing else.
        let (top, _, _) = *stroke(&mut a, &p, c + 6.0, 0.0).last().unwrap();
        assert!((top - (c + a.shift + 6.0)).abs() < 0.5, "{top}");
        stroke(&mut a, &p, c + 6.0, 0.0);
        a.touch.shift = 6.0;
        assert!(!a.forget_apply_in_free_travel(&CURVE, c - 5.0));
        assert_eq!(a.touch.shift, 6.0);
        assert!(a.forget_apply_in_free_travel(&CURVE, c + a.shift - 6.5));
        assert_eq!(a.touch.shift, 0.0);
    }

    #[test]
    fn a_small_or_earlier_contact_and_friction_are_left_to_the_bins() {
        let p = params();
        let c = CURVE.contact_angle;
        for (contact, e) in [(c + 1.0, 0.0), (c - 3.0, 0.0), (c, 1500.0)] {
            let mut a = Adaptation::default();
            let placed = stroke(&mut a, &p, contact, e);
            assert!(
                placed.iter().all(|&(_, _, shift)| shift == 0.0),
                "{contact} {e}"
            );
        }
    }

    #[test]
    fn a_state_out_of_its_ranges_is_refused_by_name() {
        let mut a = Adaptation::default();
        a.check().unwrap();
        for (friction, quantity) in [
            ((0.0, 2.0 * FRICTION_LIMIT), "friction_e1"),
            ((f64::NAN, 0.0), "friction_e0"),
        ] {
            a.friction = friction;
            let error = a.check().unwrap_err();
            assert_eq!(error.quantity, quantity, "{error}");
        }
        a.friction = (0.0, 0.0);
        // An apply's shift is 0 or beyond the threshold, never back from the adapted contact.
        for (shift, weight, moment, quantity) in [
            (0.5 * TOUCH_THRESHOLD, 0.0, 0.0, "apply_contact_shift"),
            (-2.0, 0.0, 0.0, "apply_contact_shift"),
            (0.0, f64::NAN, 0.0, "apply_contact_weight"),
            (0.0, 0.0, f64::INFINITY, "apply_contact_moment"),
        ] {
            a.touch = Touch {
                shift,
                weight,
                moment,
                ..Touch::default()
            };
            let error = a.check().unwrap_err();
            assert_eq!(error.quantity, quantity, "{error}");
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = AdaptiveParams {
            estimator_mode: 2,
            ..AdaptiveParams::DOCUMENTED
        };
        let p = crate::estimator::EstimatorParams {
            adaptive: p,
            ..crate::estimator::EstimatorParams::DOCUMENTED
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "estimator_mode = 2 must be in [0, 1]"
        );
        let p = crate::estimator::EstimatorParams {
            adaptive: AdaptiveParams {
                standstill_noise_ratio: 0.5,
                ..AdaptiveParams::DOCUMENTED
            },
            ..crate::estimator::EstimatorParams::DOCUMENTED
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "standstill_noise_ratio = 0.5 must be in [1, 1e9]"
        );
    }
}
