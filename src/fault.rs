//! Sensor fault detection, isolation and fallback around the [`VirtualSensor`].
//!
//! Per sample the detector sees what the estimator has: the encoder angle and the q-axis
//! current, the two model forces, the encoder speed and the filtered current of the
//! differentiator, and the step `h`. Every threshold is in continuous time (seconds, rad/s^2,
//! newtons), so the detector means the same at any communication step.
//!
//! - **Encoder jump**: the angle's second difference beyond what `acceleration_limit` allows
//!   over the step (plus `angle_tolerance` for the quantisation). The jump, that excess less
//!   what the last acceleration explains, is removed from every later angle (a lost count
//!   does not come back), so both models go on with the corrected angle. Beyond the bound the
//!   same way at the next sample too, the motion outran the prediction (a stop at a high
//!   force): no jump, the first is given back. While a current fault is active (a broken
//!   current loop drives the motor beyond the limit) against [`CURRENT_FAULT_ACCELERATION`]
//!   times the limit, at steps up to 0.5 ms and from a moving angle only (a still one may be
//!   a master's held sample, which a dropout's current cannot show); not after a skipped
//!   sample.
//! - **Encoder frozen**: the angle exactly repeated while the motor must be moving: after
//!   a last motion too fast to stop within the still time at `acceleration_limit`, or while
//!   the current's torque and the stiffness model's load disagree by more than
//!   `imbalance_force` plus that load (as force) for `frozen_time`. A freeze shorter than
//!   that shows when the angle catches up: a step beyond the jump bound after a still against
//!   that imbalance, the way of the drive and no farther than the motor can go. It is no jump
//!   (nothing is removed) but an encoder fault.
//! - **Current invalid**: NaN, infinite or beyond `current_limit` for `stuck_time` and 3
//!   samples (shorter, the samples are skipped as without the detector).
//! - **Current stuck** (a dropout to zero included): the reading exactly repeated for
//!   `stuck_time`, and 5 times over 3 ms or 8 times at samples where the angle moved, or 9
//!   times and 5 ms (a noisy sensor repeats a few times by chance, a still motor's current most
//!   often), but for an exact 0 at rest in free travel: a de-energised motor's.
//! - **Current offset or gain error**: in free motion (the motor moving below the contact
//!   angle, where the stiffness model is 0 and the clamp force truly is), the torque model's
//!   force is its own error alone: friction and inertia, no force-dependent term. An offset
//!   shows in `b0` of [`offset`]'s fit over the last episode of each direction (km/gamma =
//!   1.15 kN per A), a gain error `g` in the slope `b1 = (g - 1)/g` on `km i_f / gamma`,
//!   averaged over the episodes in which `km i_f / gamma` spreads (an apply's acceleration; a
//!   release's even motion measures none). `|b0|` beyond `residual_threshold` or `|b1|` beyond
//!   `gain_threshold` is a current fault, until the episodes fit healthy again.
//!   (In contact a current offset cannot be told from a stiffness-model error of the same size
//!   by the residual: both bias one model against the other in both directions.)
//!
//! Isolation: current faults touch the torque model only, encoder faults both. Fallback: on a
//! current fault the fused output is the stiffness model; on a frozen or lost encoder, the
//! stiffness model's curve at the angle of a [`Rotor`] run forward on the current from the
//! last angle it could trust (the torque model's inertia term needs the encoder: at
//! standstill it read the rotor's accelerations as force), at least 0; once the angle has
//! caught up, the stiffness model (the torque model's differentiator restarts at rest on the
//! catch-up and settles); on both, the last estimate held. A fault clears `recovery_time`
//! after its last evidence (hysteresis).

use serde::{Deserialize, Serialize};

use crate::estimator::{
    Discretisation, Estimate, EstimatorParams, SampleStatus, StateError, VirtualSensor,
};
use crate::torque_balance::{Rotor, RotorSubsteps};

/// The bounds of the detector's parameters, `(min, max)`, as in [`crate::estimator::bounds`].
pub mod bounds {
    use crate::estimator::bounds::Bounds;

    /// `fault_detection`: 0 = off, 1 = on.
    pub const DETECTION: (i32, i32) = (0, 1);
    /// [s]
    pub const TIME: Bounds = (Some(0.0), Some(10.0));
    /// [rad/s^2]
    pub const ACCELERATION: Bounds = (Some(1.0), Some(1e9));
    /// [rad]
    pub const ANGLE: Bounds = (Some(0.0), Some(1e3));
    /// [N]
    pub const FORCE: Bounds = (Some(0.0), Some(1e7));
    /// [1]
    pub const GAIN: Bounds = (Some(0.0), Some(10.0));
}

/// `fault_status` bits.
pub mod status {
    /// Current-sensor fault: the fused output is the stiffness model.
    pub const CURRENT: u32 = 1;
    /// Encoder fault (a jump, removed from the angle, or a frozen encoder).
    pub const ENCODER: u32 = 2;
}

/// Speed beyond which the motor counts as moving for the free-motion fit [rad/s].
const MOTION_SPEED: f64 = 20.0;
/// Free motion: this far below the contact angle at least [rad] (the encoder's zero error and
/// the wear of a field brake move the true contact by a few rad).
const FREE_MARGIN: f64 = 6.0;
/// The free-motion fit judges offsets at steps up to this [s]: at longer ones the current read
/// once a step misses the current's response to the step's held inputs (a healthy sensor's
/// offset on the presets and variants: 0.58 kN at 0.1-0.2 ms, 0.96 kN at 0.5 ms, 2.7 kN at
/// 1 ms, 5.3 kN at 2 ms).
const OFFSET_MAX_STEP: f64 = 5e-4;
/// ... and gain errors at steps up to this [s] (at 2 ms a healthy stepwise apply's slope is
/// 0.17).
const GAIN_MAX_STEP: f64 = 1e-3;
/// Steps within this relative spread count as one step for the free-motion fits: a real-time
/// master's jitter (with 1e-6, +-0.01 % of jitter kept a +2 A offset from being found), not
/// a master cycling its steps (0.2 and 1 ms: a factor 5).
const STEP_JITTER: f64 = 0.05;
/// A free-motion fit judges after this much motion [s]: the first milliseconds of an apply
/// from rest are the torque model's acceleration transient (at 0.5 ms, a healthy 5 ms fit's
/// offset reached 1.4 kN on the presets' random profile, a 10 ms one 0.96 kN at most).
const FIT_TIME: f64 = 10e-3;
/// The offset's fit takes a slope on `km i_f / gamma` only where it spreads by this (pooled
/// standard deviation) [N]: a release's free motion spreads 0.6-0.8 kN.
const SLOPE_SPREAD: f64 = 2000.0;
/// ... and on the speed where it spreads by this [rad/s].
const SPEED_SPREAD: f64 = 50.0;
/// The gain is judged by an episode's slope of `r` on `km i_f / gamma` alone only where that
/// spreads by this [N]: the slope's error from the torque model's own falls with the spread.
/// The stepwise profile's applies from rest spread about 10 kN, the random profile's
/// 2.4-5.3 kN, whose healthy slopes reach -0.124 at 0.2 ms (100 noise seeds; 7 of them
/// alarmed with this at 2 kN) and, from 6 kN, -0.087 at 0.2 ms and -0.118 at 0.5 ms. From
/// 8 kN healthy slopes stay within 0.056 at 0.2-1 ms (stepwise, abs, panic, 20-40 noise
/// seeds); gain x1.2 gives 0.16-0.18, x0.8 -0.24.
const GAIN_SPREAD: f64 = 8000.0;
/// An exactly repeated current is stuck only after this many repeats as well (at a long
/// step, `stuck_time` is few samples, and a noisy reading repeats by chance: a still motor's
/// current, in the multi-stop profiles' stops at 0.5-2 ms, 90 runs, 4 times 1369 times, 5
/// times 173, 6 times 17, each repeat a tenth as likely as one fewer).
const MIN_REPEATS: u32 = 9;
/// ... or this many at samples where the angle moved, over `MOVING_STUCK_TIME`, or
/// `MANY_MOVING_REPEATS` (chance repeats in the fault-free runs at 0.5-2 ms: 3 in 5 of 48 runs,
/// 4 in 2 of 150 with other noise seeds, 5 (2.5 ms at 0.5 ms) in 1 of 621 with the presets and
/// variants).
const MIN_MOVING_REPEATS: u32 = 5;
/// [s]
const MOVING_STUCK_TIME: f64 = 3e-3;
/// At 0.2 ms `stuck_time` is 8 samples: a zero current found after 3 ms in place of 1.6 ms
/// costs the fallback 14 % of RMSE.
const MANY_MOVING_REPEATS: u32 = 8;
/// Short of those, a repeated current is stuck only after this long as well [s]: a still
/// motor's current repeats by chance (6 times at 0.5 ms, once in 250 fault-free runs).
const STILL_STUCK_TIME: f64 = 5e-3;
/// A bad current is a dropout only after this many samples in a row as well (a log's odd
/// NaN field, two at 1 kHz, stays a skipped sample).
const MIN_INVALID: u32 = 3;
/// Share of the stiffness model's force added to `imbalance_force` (the stiction band and the
/// stiffness model's error grow with the force; on a plant it was not calibrated on, the model
/// was measured 2x off in holds).
const IMBALANCE_SHARE: f64 = 1.0;

/// Whether `time`, a sum of steps, has reached `limit` (up to the sum's rounding).
fn lasted(time: f64, limit: f64) -> bool {
    time >= limit * (1.0 - 1e-9)
}

/// The detector's constants.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultParams {
    /// 1 = detection, isolation and fallback on; 0 = off (the estimator alone).
    pub detection: u32,
    /// An exactly repeated current reading for this long is a stuck sensor [s].
    pub stuck_time: f64,
    /// Largest |motor acceleration| [rad/s^2].
    pub acceleration_limit: f64,
    /// Quantisation margin of the encoder tests [rad].
    pub angle_tolerance: f64,
    /// A still encoder against a torque imbalance for this long is frozen [s].
    pub frozen_time: f64,
    /// Largest |km i_f / gamma - stiffness model| of a resting motor [N].
    pub imbalance_force: f64,
    /// Largest |offset| of the free-motion fit of a healthy current sensor [N].
    pub residual_threshold: f64,
    /// Largest |slope| of the free-motion fit of a healthy current sensor [1].
    pub gain_threshold: f64,
    /// A fault clears this long after its last evidence [s].
    pub recovery_time: f64,
}

impl FaultParams {
    /// The documented defaults (on).
    pub const DOCUMENTED: FaultParams = FaultParams {
        detection: 1,
        stuck_time: 1.5e-3,
        acceleration_limit: 2e5,
        angle_tolerance: 0.03,
        frozen_time: 5e-3,
        imbalance_force: 3000.0,
        residual_threshold: 1000.0,
        gain_threshold: 0.1,
        recovery_time: 0.05,
    };

    /// Every Real parameter by its FMU variable name, with its value and its bounds.
    pub fn table(&self) -> [(&'static str, f64, crate::estimator::bounds::Bounds); 8] {
        [
            ("stuck_time", self.stuck_time, bounds::TIME),
            (
                "acceleration_limit",
                self.acceleration_limit,
                bounds::ACCELERATION,
            ),
            ("angle_tolerance", self.angle_tolerance, bounds::ANGLE),
            ("frozen_time", self.frozen_time, bounds::TIME),
            ("imbalance_force", self.imbalance_force, bounds::FORCE),
            ("residual_threshold", self.residual_threshold, bounds::FORCE),
            ("gain_threshold", self.gain_threshold, bounds::GAIN),
            ("recovery_time", self.recovery_time, bounds::TIME),
        ]
    }
}

impl Default for FaultParams {
    fn default() -> Self {
        FaultParams::DOCUMENTED
    }
}

/// The detector's constants for one step `h` (in [`Discretisation`], evaluated once per step
/// size): the expressions of [`FaultDetector::step`] they stand for, so the same bits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultConstants {
    /// The jump test's bound after an interval of `h` as well.
    jump_bound: f64,
    /// The rotor's substeps over `h`, and its load's gain over the curve, `1 / (1 - a0)`.
    rotor: RotorSubsteps,
    load_gain: f64,
}

impl FaultConstants {
    /// The constants for the step `h`, Eq. (14)'s lag `a0` at the reference period.
    pub fn new(fp: &FaultParams, a0: f64, h: f64) -> Self {
        FaultConstants {
            jump_bound: jump_bound(fp, h, h),
            rotor: Rotor::substeps(h),
            load_gain: 1.0 / (1.0 - a0),
        }
    }
}

/// The largest |second difference| of the angle over the intervals `h1` then `h` [rad]: the
/// quantisation margin and the motion `acceleration_limit` allows.
#[inline]
fn jump_bound(fp: &FaultParams, h: f64, h1: f64) -> f64 {
    jump_bound_at(fp, fp.acceleration_limit, h, h1)
}

/// [`jump_bound`] at the acceleration limit `limit` [rad/s^2].
#[inline]
fn jump_bound_at(fp: &FaultParams, limit: f64, h: f64, h1: f64) -> f64 {
    fp.angle_tolerance * (1.0 + h / h1) + limit * h * (h + h1) / 2.0
}

/// How far beyond `acceleration_limit` a broken current loop may drive the motor: the jump
/// test's limit while a current fault is active. Measured on the stepwise profile, current
/// faults of every kind at five onsets, steps 0.1-2 ms: the angle's second difference beyond
/// its quantisation margin up to 2.5 x (a zero reading in the apply at 0.5-1 ms).
const CURRENT_FAULT_ACCELERATION: f64 = 4.0;

/// Longest step of the jump test while a current fault is active [s]: beyond, the broken
/// loop's motion within one step is not told from a jump (at 1 ms a 1 rad jump in the
/// stepwise hold with a stuck reading was removed as 1.54 rad).
const CURRENT_FAULT_MAX_STEP: f64 = 5e-4 * (1.0 + 1e-9);

/// The encoder history of the jump and freeze tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Encoder {
    /// The previous raw and corrected angles [rad].
    raw: f64,
    angle: f64,
    /// Speed over the previous interval [rad/s] and that interval [s] (none after a restart).
    rate: Option<(f64, f64)>,
    /// The least |speed| at the end of the last interval in which the angle changed, from its
    /// change less `angle_tolerance` and from `acceleration_limit` [rad/s].
    moving_speed: f64,
    /// The mean |speed| over that interval [rad/s].
    moving_mean: f64,
    /// The jump removed at this angle, 0 if none [rad].
    jump: f64,
    /// The acceleration from the last two speeds, 0 if unknown [rad/s^2].
    acceleration: f64,
    /// The signed speed of the last interval in which the angle changed [rad/s], and whether
    /// the still since then has been the master's: angle and current repeated bit for bit, a
    /// sample held or sent again (a frozen encoder's current goes on changing).
    before: f64,
    held: bool,
}

/// The time-weighted sums of one free-motion episode: the residual `r` against
/// `x = km i_f / gamma` and the speed `w`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Fit {
    time: f64,
    /// The shortest and the longest step of its samples [s]: a fit is judged only at one
    /// step, and only at the steps it holds at.
    shortest: f64,
    longest: f64,
    x: f64,
    w: f64,
    r: f64,
    xx: f64,
    xw: f64,
    ww: f64,
    xr: f64,
    wr: f64,
}

/// The time-weighted covariances of a [`Fit`]'s `(x, w)` and of each with `r`.
struct Spread {
    xx: f64,
    xw: f64,
    ww: f64,
    xr: f64,
    wr: f64,
}

impl Fit {
    fn add(&mut self, x: f64, w: f64, r: f64, h: f64) {
        self.shortest = if self.time == 0.0 {
            h
        } else {
            self.shortest.min(h)
        };
        self.time += h;
        self.longest = self.longest.max(h);
        self.x += h * x;
        self.w += h * w;
        self.r += h * r;
        self.xx += h * x * x;
        self.xw += h * x * w;
        self.ww += h * w * w;
        self.xr += h * x * r;
        self.wr += h * w * r;
    }

    /// Whether it has lasted `FIT_TIME`.
    fn judged(&self) -> bool {
        self.time >= FIT_TIME
    }

    /// Whether its samples all came after one step, at most `step`, to within
    /// [`STEP_JITTER`].
    fn within(&self, step: f64) -> bool {
        self.longest <= step * (1.0 + STEP_JITTER)
            && self.longest <= self.shortest * (1.0 + STEP_JITTER)
    }

    /// The means of `x`, `w` and `r`.
    fn means(&self) -> (f64, f64, f64) {
        (self.x / self.time, self.w / self.time, self.r / self.time)
    }

    /// The sums of the products of the deviations from the means.
    fn spread(&self) -> Spread {
        let (mx, mw, mr) = self.means();
        Spread {
            xx: (self.xx - self.x * mx).max(0.0),
            xw: self.xw - self.x * mw,
            ww: (self.ww - self.w * mw).max(0.0),
            xr: self.xr - self.x * mr,
            wr: self.wr - self.w * mr,
        }
    }

    /// The gain's slope of `r` on `x` alone, where `x` spreads by `GAIN_SPREAD` (standard
    /// deviation).
    fn gain_slope(&self) -> Option<f64> {
        let s = self.spread();
        (s.xx >= GAIN_SPREAD * GAIN_SPREAD * self.time).then(|| s.xr / s.xx)
    }
}

/// The current offset of the last closing and opening episodes: `b0` of
/// `r = b0 + c sign(w) + b1 x + b2 w`, least squares over both. The friction's error is odd in
/// the speed, Coulomb (`c`) and viscous (`b2`, the same in both directions), and cancels
/// whatever the two strokes' speeds; `b1` takes the inertia's and a gain's error. `b1` is fitted
/// only where `x` spreads by `SLOPE_SPREAD`, `b2` where `w` spreads by `SPEED_SPREAD` (pooled
/// standard deviations about each episode's means).
fn offset(closing: &Fit, opening: &Fit) -> f64 {
    let (c, o) = (closing.spread(), opening.spread());
    let time = closing.time + opening.time;
    let (xx, xw, ww) = (c.xx + o.xx, c.xw + o.xw, c.ww + o.ww);
    let (xr, wr) = (c.xr + o.xr, c.wr + o.wr);
    let use_x = xx >= SLOPE_SPREAD * SLOPE_SPREAD * time;
    let use_w = ww >= SPEED_SPREAD * SPEED_SPREAD * time;
    let (b1, b2) = match (use_x, use_w) {
        (true, true) => {
            let det = xx * ww - xw * xw;
            ((ww * xr - xw * wr) / det, (xx * wr - xw * xr) / det)
        }
        (true, false) => (xr / xx, 0.0),
        (false, true) => (0.0, wr / ww),
        (false, false) => (0.0, 0.0),
    };
    let intercept = |f: &Fit| {
        let (mx, mw, mr) = f.means();
        mr - b1 * mx - b2 * mw
    };
    0.5 * (intercept(closing) + intercept(opening))
}

/// A fault flag with hysteresis: set by evidence, cleared `recovery_time` after the last.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Flag {
    active: bool,
    /// Seconds since the last evidence.
    quiet: f64,
}

impl Flag {
    fn update(&mut self, evidence: bool, h: f64, recovery: f64) {
        if evidence {
            self.active = true;
            self.quiet = 0.0;
        } else if self.active {
            self.quiet += h;
            self.active = self.quiet < recovery;
        }
    }
}

/// The clamp force at the angle [N] of the static curve ([`VirtualSensor::curve`] at the
/// reference period, at a lag `a0` its gain over `1 - a0`) and its slope [N/rad], that load the
/// [`Rotor`].
#[inline]
fn rotor_load(
    sensor: &VirtualSensor,
    p: &EstimatorParams,
    d: &Discretisation,
) -> impl Fn(f64) -> (f64, f64) + Copy {
    let (curve, gain) = (sensor.curve(p, &p.stiffness), d.fault.load_gain);
    move |angle| {
        (
            gain * curve.input_force(angle),
            gain * curve.input_slope(angle),
        )
    }
}

/// The kind of an encoder fault, which decides the output while it lasts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
enum EncoderFault {
    /// A jump, removed from the angle: the fused estimate on the corrected angle.
    #[default]
    Jump,
    /// A still (or lost) encoder: the curve at the rotor's angle, at least 0.
    Frozen,
    /// The angle caught up after a freeze, the differentiator restarted at rest there: the
    /// stiffness model on the angle, right again, while the torque model's speed and
    /// acceleration settle.
    CaughtUp,
}

/// The detector's state between samples.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FaultDetector {
    encoder: Option<Encoder>,
    /// Correction added to the raw angle: minus the jumps found [rad].
    correction: f64,
    /// Seconds the angle has been exactly still, and of those against a torque imbalance, and
    /// that imbalance's direction (1 closing, -1 opening).
    still: f64,
    imbalanced: f64,
    drive: f64,
    /// What the encoder fault under way is (a freeze's end is no jump).
    encoder_kind: EncoderFault,
    /// The last plausible current [A], seconds it has been exactly repeated, and seconds of
    /// implausible (NaN, infinite, beyond `current_limit`) samples in a row.
    current: Option<f64>,
    repeated: f64,
    repeats: u32,
    /// Of those repeats, the ones at a sample where the angle moved.
    moving_repeats: u32,
    invalid: f64,
    invalids: u32,
    /// Seconds and samples of implausible angles (NaN, infinite, beyond `angle_limit`) in a
    /// row.
    lost: f64,
    losts: u32,
    /// The free-motion fit under way, and the last of each direction (closing, opening)
    /// that lasted `FIT_TIME`.
    fit: Fit,
    fitted: [Option<Fit>; 2],
    /// Seconds since the last invalid or stuck current (the fit waits `recovery_time`).
    direct_quiet: f64,
    current_fault: Flag,
    encoder_fault: Flag,
    /// The rotor run forward on the current ([`Rotor`]), none before the first angle.
    rotor: Option<Rotor>,
    /// The output of the last sample [N].
    output: f64,
}

impl FaultDetector {
    /// `fault_status`: [`status`] bits.
    #[inline]
    pub fn status(&self) -> u32 {
        u32::from(self.current_fault.active) * status::CURRENT
            + u32::from(self.encoder_fault.active) * status::ENCODER
    }

    /// Whether a fault is active: what an adaptive estimator must not learn from.
    #[inline]
    pub fn fault_active(&self) -> bool {
        self.status() != 0
    }

    /// Checks a deserialized state as [`VirtualSensor::check`] does the sensor's: every
    /// quantity finite, the held output within `force_limit`, the angle correction within
    /// `angle_limit`.
    ///
    /// # Errors
    /// The first quantity that is not, named.
    pub fn check(&self, p: &EstimatorParams) -> Result<(), StateError> {
        let within = |quantity, value: f64, limit: f64| {
            if value.abs() <= limit {
                Ok(())
            } else {
                Err(StateError { quantity, value })
            }
        };
        within("fault detector output", self.output, p.force_limit)?;
        within("fault detector correction", self.correction, p.angle_limit)?;
        let rotor = self.rotor.unwrap_or_default();
        within(
            "fault detector rotor angle",
            rotor.angle,
            2.0 * p.angle_limit,
        )?;
        within("fault detector rotor stop", rotor.stop, 2.0 * p.angle_limit)?;

        let fits = [Some(self.fit), self.fitted[0], self.fitted[1]];
        let encoder = self.encoder.unwrap_or_default();
        let (rate, interval) = encoder.rate.unwrap_or_default();
        for (quantity, value) in [
            ("still", self.still),
            ("imbalanced", self.imbalanced),
            ("drive", self.drive),
            ("current", self.current.unwrap_or_default()),
            ("repeated", self.repeated),
            ("invalid", self.invalid),
            ("lost", self.lost),
            ("direct_quiet", self.direct_quiet),
            (
                "fit",
                fits.iter().flatten().fold(0.0, |sum, f| {
                    sum + f.time
                        + f.shortest
                        + f.longest
                        + f.x
                        + f.w
                        + f.r
                        + f.xx
                        + f.xw
                        + f.ww
                        + f.xr
                        + f.wr
                }),
            ),
            ("quiet", self.current_fault.quiet + self.encoder_fault.quiet),
            (
                "encoder",
                encoder.raw
                    + encoder.angle
                    + encoder.moving_speed
                    + encoder.moving_mean
                    + encoder.jump
                    + encoder.acceleration
                    + encoder.before,
            ),
            ("rate", rate + interval),
            ("rotor", rotor.speed + rotor.current),
        ] {
            within(quantity, value, f64::MAX)?;
        }
        Ok(())
    }

    /// The correction added to the raw angle [rad]: minus the encoder jumps found.
    pub fn angle_correction(&self) -> f64 {
        self.correction
    }

    /// One sample through `sensor` ([`VirtualSensor::step`]) with detection, isolation and
    /// fallback; with `p.fault.detection == 0`, or an angle that the sensor skips, the sensor
    /// alone.
    #[inline(always)]
    pub fn step<'a>(
        &mut self,
        sensor: &'a mut VirtualSensor,
        p: &EstimatorParams,
        d: &Discretisation,
        motor_angle: f64,
        current_q: f64,
    ) -> &'a Estimate {
        let fp = &p.fault;
        if fp.detection == 0 {
            return sensor.step(p, d, motor_angle, current_q);
        }
        // A fault detected up to the last sample is not learned as drift.
        sensor.freeze_adaptation(self.fault_active());
        let valid = current_q.is_finite() && current_q.abs() <= p.current_limit;
        let load = rotor_load(sensor, p, d);
        if let Some(r) = self.rotor.as_mut() {
            let current = if valid { current_q } else { r.current };
            // Within the corrected angles' range (raw and correction each within `angle_limit`).
            r.advance(
                &p.torque_balance,
                load,
                current,
                &d.fault.rotor,
                sensor.curve_estimate(p).0,
                2.0 * p.angle_limit,
            );
        }
        if !motor_angle.is_finite() || motor_angle.abs() > p.angle_limit {
            // Skipped by the sensor; the next interval's speed is unknown: no jump test on it.
            if let Some(e) = self.encoder.as_mut() {
                e.rate = None;
            }
            self.lost += d.step;
            self.losts = self.losts.saturating_add(1);
            let status = sensor.step(p, d, motor_angle, current_q).status;
            if !lasted(self.lost, fp.stuck_time) || self.losts < MIN_INVALID {
                return sensor.estimate();
            }
            // A lost encoder, as a frozen one: the curve at the rotor's angle (a pad pulls no
            // force), before any angle the torque model at standstill; with the current lost
            // too, the last estimate held.
            self.encoder_fault.update(true, d.step, fp.recovery_time);
            self.encoder_kind = EncoderFault::Frozen;
            let output = match (valid && !self.current_fault.active, self.rotor) {
                (true, Some(r)) => load(r.angle).0,
                (true, None) => d.at_rest.force(current_q),
                (false, _) => self.output,
            };
            self.output = output.max(0.0).min(p.force_limit);
            sensor.fall_back(self.output, status);
            return sensor.estimate();
        }
        if self.losts > 0 && self.encoder_kind == EncoderFault::Frozen {
            // The angle is back after a lost stretch: as after a freeze's catch-up, the
            // stiffness model until the fault clears (the differentiator restarts on it).
            self.encoder_kind = EncoderFault::CaughtUp;
        }
        self.lost = 0.0;
        self.losts = 0;
        let h = d.step;
        // A bad current is skipped (as without the detector) until it has lasted
        // `stuck_time`: then it is a dropout, and the angle goes on alone.
        if valid {
            self.invalid = 0.0;
            self.invalids = 0;
        } else if !self.current_fault.active {
            self.invalid += h;
            self.invalids = self.invalids.saturating_add(1);
            if !lasted(self.invalid, fp.stuck_time) || self.invalids < MIN_INVALID {
                return sensor.step(p, d, motor_angle, current_q);
            }
        }
        if !valid && sensor.skipped() > 0.0 {
            // A dropout's skipped samples: the last interval is unknown, no jump test on this
            // one (after a shorter burst, on the interval with them).
            if let Some(e) = self.encoder.as_mut() {
                e.rate = None;
            }
        }
        // The time since the last angle judged: the sensor's skipped samples are in it.
        let interval = sensor.skipped() + h;
        let held = valid
            && self
                .current
                .is_some_and(|c| c.to_bits() == current_q.to_bits());
        let span = self.still + interval;
        let (angle, jumped, overran, caught_up) =
            self.encoder_check(fp, d, motor_angle, h, interval, held);
        let previous = self.current;
        if valid {
            if held {
                self.repeated += h;
                self.repeats = self.repeats.saturating_add(1);
                if self.still == 0.0 {
                    self.moving_repeats = self.moving_repeats.saturating_add(1);
                }
            } else {
                self.repeated = 0.0;
                self.repeats = 0;
                self.moving_repeats = 0;
            }
            self.current = Some(current_q);
        }
        let current = if valid {
            current_q
        } else {
            previous.unwrap_or(0.0)
        };
        // A de-energised motor at rest in free travel reads exactly 0 (no force, no fault);
        // stuck there, the reading shows as stuck at the next motion.
        let idle = || current_q == 0.0 && angle < sensor.curve_estimate(p).0 - FREE_MARGIN;
        let stuck = valid
            && lasted(self.repeated, fp.stuck_time)
            && ((self.moving_repeats >= MIN_MOVING_REPEATS
                && (lasted(self.repeated, MOVING_STUCK_TIME)
                    || self.moving_repeats >= MANY_MOVING_REPEATS))
                || (self.repeats >= MIN_REPEATS
                    && lasted(self.repeated, STILL_STUCK_TIME)
                    && !idle()));

        if caught_up {
            // The catch-up is the motion missed, not an acceleration of the motor: the
            // differentiator starts again at rest there (its step would ring in the torque
            // model for milliseconds, tens of kN, and restart the filter as diverged).
            sensor.restart_motion();
        }
        let e = *sensor.step_inlined(p, d, angle, current);
        let (speed, filtered) = sensor.speed_and_current();

        // A still encoder against a torque imbalance: frozen.
        let at_rest = d.at_rest.force(filtered);
        let imbalance = fp.imbalance_force + IMBALANCE_SHARE * e.stiffness.abs();
        if self.still > 0.0 && valid && (at_rest - e.stiffness).abs() > imbalance {
            self.imbalanced += h;
            self.drive = (at_rest - e.stiffness).signum();
        } else {
            self.imbalanced = 0.0;
        }
        let frozen = overran || (self.still > 0.0 && lasted(self.imbalanced, fp.frozen_time));
        self.track_rotor(fp, angle, current, span);

        if !valid || stuck {
            // A fit over a broken current loop's motion says nothing of the sensor after it.
            self.fitted = [None, None];
            self.direct_quiet = 0.0;
        } else {
            self.direct_quiet += h;
        }
        // The free-motion fit, on a current plausible for `recovery_time` and a moving,
        // healthy encoder.
        let free = lasted(self.direct_quiet, fp.recovery_time)
            && self.still == 0.0
            && !self.encoder_fault.active
            && speed.abs() > MOTION_SPEED
            && angle < p.stiffness.contact_angle - FREE_MARGIN;
        if free {
            let x = p.torque_balance.torque_constant / p.torque_balance.gear_gain * filtered;
            self.fit.add(x, speed, e.torque - e.stiffness, h);
            if self.fit.judged() {
                self.fitted[usize::from(speed < 0.0)] = Some(self.fit);
            }
        } else {
            self.fit = Fit::default();
        }
        // The offset, once both directions are fitted. The gain, then too: the mean of the
        // slopes measured; a release alone measures none.
        let (offset_evidence, gain_evidence) = match &self.fitted {
            [Some(closing), Some(opening)] => {
                // Each judged only on fits made at one step where it holds. Under a master
                // that varies its step a 2 ms step spoils an episode; at random steps of
                // 0.05-0.5 ms a healthy offset reached the 1 kN threshold on city.
                let slope = |f: &Fit| f.gain_slope().filter(|_| f.within(GAIN_MAX_STEP));
                (
                    closing.within(OFFSET_MAX_STEP)
                        && opening.within(OFFSET_MAX_STEP)
                        && offset(closing, opening).abs() > fp.residual_threshold,
                    match (slope(closing), slope(opening)) {
                        (Some(a1), Some(r1)) => (0.5 * (a1 + r1)).abs() > fp.gain_threshold,
                        (Some(b1), None) | (None, Some(b1)) => b1.abs() > fp.gain_threshold,
                        (None, None) => false,
                    },
                )
            }
            _ => (false, false),
        };
        let residual_evidence = offset_evidence || gain_evidence;

        self.current_fault
            .update(!valid || stuck || residual_evidence, h, fp.recovery_time);
        self.encoder_fault
            .update(jumped || frozen || caught_up, h, fp.recovery_time);
        if frozen {
            self.encoder_kind = EncoderFault::Frozen;
        } else if caught_up {
            self.encoder_kind = EncoderFault::CaughtUp;
        } else if !self.encoder_fault.active {
            self.encoder_kind = EncoderFault::Jump;
        }
        let output = match (self.current_fault.active, self.encoder_fault.active) {
            (false, false) => e.clamp_force,
            (true, false) => e.stiffness,
            (false, true) => match self.encoder_kind {
                EncoderFault::Jump => e.clamp_force,
                // A pad pulls no force: a current driving the motor back is no negative one.
                EncoderFault::Frozen => self.rotor.map_or(0.0, |r| load(r.angle).0.max(0.0)),
                EncoderFault::CaughtUp => e.stiffness,
            },
            // The last estimate, held; a pad pulls no force (a zero current's last samples
            // may have read one).
            (true, true) => self.output.max(0.0),
        };
        // `clamp` without its check of the bounds' order (`force_limit > 0`).
        let output = if output < -p.force_limit {
            -p.force_limit
        } else if output > p.force_limit {
            p.force_limit
        } else {
            output
        };
        let status = if !current_q.is_finite() {
            SampleStatus::NonFinite
        } else if !valid {
            SampleStatus::OutOfRange
        } else {
            e.status
        };
        if output.to_bits() != e.clamp_force.to_bits() || status != e.status {
            sensor.fall_back(output, status);
        }
        self.output = output;
        sensor.estimate()
    }

    /// The rotor on the corrected `angle` after `span` seconds since the last count: set to it
    /// when the angle moved; at rest on it when still, unless the still could be a freeze: a
    /// last motion too fast to stop unseen ([`FaultParams::angle_tolerance`] away at
    /// `acceleration_limit`), a torque imbalance, or a freeze found; else run forward on the
    /// current.
    #[inline]
    fn track_rotor(&mut self, fp: &FaultParams, angle: f64, current: f64, span: f64) {
        let Some(r) = self.rotor.as_mut() else {
            self.rotor = Some(Rotor::at(angle, current));
            return;
        };
        if self.still == 0.0 {
            r.correct(angle, span);
            return;
        }
        let v = self.encoder.map_or(0.0, |e| e.moving_speed);
        let frozen = self.encoder_fault.active && self.encoder_kind == EncoderFault::Frozen;
        if !frozen
            && self.imbalanced == 0.0
            && v * v <= 2.0 * fp.acceleration_limit * fp.angle_tolerance
        {
            r.rest_at(angle);
        }
    }

    /// The jump and freeze tests on a finite raw angle: the corrected angle, whether it jumped
    /// (the jump is removed), whether it has been still for longer than a motor moving at the
    /// last speed can stop in, and whether it caught up after a freeze (a step beyond the jump
    /// bound, but no jump).
    #[inline]
    fn encoder_check(
        &mut self,
        fp: &FaultParams,
        d: &Discretisation,
        raw: f64,
        h: f64,
        interval: f64,
        held: bool,
    ) -> (f64, bool, bool, bool) {
        let Some(prev) = self.encoder else {
            self.encoder = Some(Encoder {
                raw,
                angle: raw + self.correction,
                rate: None,
                moving_speed: 0.0,
                moving_mean: 0.0,
                jump: 0.0,
                acceleration: 0.0,
                before: 0.0,
                held: false,
            });
            return (raw + self.correction, false, false, false);
        };
        let mut angle = raw + self.correction;
        let (mut jumped, mut overran, mut caught_up) = (false, false, false);
        let (rate, moving_speed, moving_mean);
        let mut jump = 0.0;
        let mut acceleration = 0.0;
        let (mut before, mut held_still) = (prev.before, false);
        if raw.to_bits() == prev.raw.to_bits() {
            held_still = held && (self.still == 0.0 || prev.held);
            self.still += interval;
            // A last motion too fast to stop within the still time.
            let v = prev.moving_speed;
            overran = v * v > 2.0 * fp.acceleration_limit * fp.angle_tolerance
                && self.still > v / fp.acceleration_limit + fp.frozen_time;
            rate = Some((0.0, interval));
            (moving_speed, moving_mean) = (v, prev.moving_mean);
        } else {
            let span = self.still + interval;
            self.still = 0.0;
            // After a freeze the angle catches up with the motion it missed: after one found,
            // or after a still against a torque imbalance (the motor driven, its encoder
            // still), by a move the way of the drive no longer than the motor could go from
            // its mean speed before the still at `acceleration_limit`.
            let mut from = prev.angle;
            let moved = angle - from;
            let mut v = moved / interval;
            let reach = (prev.moving_mean + fp.acceleration_limit * span) * span;
            let catching_up = self.encoder_kind == EncoderFault::Frozen
                || (span > interval
                    && self.imbalanced > 0.0
                    && moved * self.drive > 0.0
                    && moved.abs() <= reach + fp.angle_tolerance);
            // After samples the master held, the motor went on at its speed from before.
            let resumed = span > interval
                && prev.held
                && (angle - (prev.angle + prev.before * span)).abs() <= jump_bound(fp, span, span);
            // A current fault may drive the motor beyond the acceleration a working current
            // loop allows: a wider bound then, at short steps and after a moving angle only.
            let limit = if self.current_fault.active {
                CURRENT_FAULT_ACCELERATION * fp.acceleration_limit
            } else {
                fp.acceleration_limit
            };
            let tested = !self.current_fault.active
                || (span == interval
                    && interval <= CURRENT_FAULT_MAX_STEP
                    && prev
                        .rate
                        .is_some_and(|(_, h1)| h1 <= CURRENT_FAULT_MAX_STEP));
            if let (Some((v1, h1)), true, false) = (prev.rate, tested, resumed) {
                let excess = angle - (prev.angle + v1 * interval);
                let bound = if !self.current_fault.active && h1 == h && interval == h {
                    d.fault.jump_bound
                } else {
                    jump_bound_at(fp, limit, interval, h1)
                };
                if excess.abs() > bound && catching_up {
                    caught_up = true;
                } else if excess.abs() > bound && excess * prev.jump > 0.0 {
                    // Beyond the bound the same way twice in a row: the motion outran the
                    // prediction (a rotor stopped short at a high force, after a wound-up
                    // loop drove it there), no jump. The last one is given back, and the
                    // speed is the motion seen.
                    self.correction += prev.jump;
                    angle += prev.jump;
                    from += prev.jump;
                    v = (angle - from) / interval;
                } else if excess.abs() > bound {
                    // The jump is what the last acceleration does not explain (the first
                    // difference alone took an apply's a h (h + h1) / 2 for jump: 0.56 rad at
                    // 2 ms).
                    let gained = prev.acceleration * (interval + h1) / 2.0;
                    let jump_size = excess - gained * interval;
                    self.correction -= jump_size;
                    angle -= jump_size;
                    jumped = true;
                    jump = jump_size;
                    v = v1 + gained;
                }
                if !caught_up {
                    let a = (v - v1) / ((interval + h1) / 2.0);
                    acceleration = a.clamp(-limit, limit);
                }
            }
            if resumed {
                v = moved / span;
            }
            if !caught_up {
                before = v;
            }
            // A catch-up's rate is no speed of the motor.
            rate = (!caught_up).then_some((v, if resumed { span } else { interval }));
            // The least mean speed the quantised angles allow (one count in 0.05 ms is no
            // 126 rad/s: the motor may just have crossed it), and the motor may have braked at
            // `acceleration_limit` through the interval (at 2 ms, by 200 rad/s: a stop at the
            // end of the interval).
            let change = (angle - from).abs();
            let least = (change - fp.angle_tolerance).max(0.0) / span;
            moving_speed = (least - 0.5 * fp.acceleration_limit * span).max(0.0);
            moving_mean = change / span;
        }
        self.encoder = Some(Encoder {
            raw,
            angle,
            rate,
            moving_speed,
            moving_mean,
            jump,
            acceleration,
            before,
            held: held_still,
        });
        (angle, jumped, overran, caught_up)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth apply past contact with a varying current, sampled at the reference period.
    fn input(k: usize) -> (f64, f64) {
        let t = k as f64 * 2e-4;
        (16.0 + 40.0 * t, 2.0 + (k % 7) as f64 * 0.05)
    }

    fn run(
        p: &EstimatorParams,
        n: usize,
        fault: impl Fn(usize, (f64, f64)) -> (f64, f64),
    ) -> (Vec<Estimate>, Vec<u32>, FaultDetector) {
        let (d, mut sensor, mut detector) = (
            p.at_step(p.sample_period),
            VirtualSensor::new(p),
            FaultDetector::default(),
        );
        let (mut out, mut status) = (Vec::new(), Vec::new());
        for k in 0..n {
            let (a, i) = fault(k, input(k));
            out.push(*detector.step(&mut sensor, p, &d, a, i));
            status.push(detector.status());
        }
        (out, status, detector)
    }

    #[test]
    fn off_is_the_estimator_alone_bit_for_bit() {
        let mut p = EstimatorParams::DOCUMENTED;
        p.fault.detection = 0;
        let (out, status, _) = run(&p, 500, |k, x| if k > 300 { (x.0, 5.0) } else { x });
        let mut sensor = VirtualSensor::new(&p);
        for (k, e) in out.iter().enumerate() {
            let x = if k > 300 { (input(k).0, 5.0) } else { input(k) };
            assert_eq!(sensor.update(&p, x.0, x.1), e);
        }
        assert!(status.iter().all(|&s| s == 0));
    }

    /// One synthetic free-motion episode of `n` samples at 0.2 ms: speed `w(k)`, `x(k)`, the
    /// residual of an offset `o`, Coulomb `c`, viscous `b2` and inertia/gain `b1` errors.
    fn episode(n: usize, w: impl Fn(f64) -> f64, x: impl Fn(f64) -> f64, o: f64) -> Fit {
        let (c, b1, b2, h) = (300.0, -0.05, 2.5, 2e-4);
        let mut fit = Fit::default();
        for k in 0..n {
            let (w, x) = (w(k as f64), x(k as f64));
            fit.add(x, w, o + c * w.signum() + b1 * x + b2 * w, h);
        }
        fit
    }

    #[test]
    fn the_offset_fit_cancels_coulomb_and_viscous_friction_at_unequal_speeds() {
        for o in [0.0, 2300.0, -2300.0] {
            // A fast apply accelerating from 200 to 600 rad/s on a falling current, a slow
            // release at -100 to -160 rad/s on an even one.
            let closing = episode(100, |k| 200.0 + 4.0 * k, |k| 20e3 - 150.0 * k, o);
            let opening = episode(300, |k| -100.0 - 0.2 * k, |k| -400.0 + (k * 0.7).sin(), o);
            assert!((offset(&closing, &opening) - o).abs() < 1e-6 * (1.0 + o.abs()));
            // A line on `x` per stroke (the closing's slope takes its speed's rise), the two
            // intercepts averaged, keeps the viscous part.
            let line = |f: &Fit| f.means().2 - f.spread().xr / f.spread().xx * f.means().0;
            assert!((0.5 * (line(&closing) + opening.means().2) - o).abs() > 700.0);
        }
    }

    /// The angle NaN for 20 ms in a hold: skipped as before for `stuck_time`, then a lost
    /// encoder (bit 2), cleared `recovery_time` after the angle is back. The output is the
    /// rotor's: at rest at the hold's angle, the current inside the stiction band, so the
    /// stiffness model there (the torque model at standstill read the current's place in the
    /// band as force: 0.66 kN off). Before, only estimator_status said so, the estimate held.
    #[test]
    fn a_lost_encoder_in_a_hold_reads_the_holds_force() {
        let p = EstimatorParams::DOCUMENTED;
        let hold = 22.0;
        let force = p.stiffness.input_force(hold);
        let tb = p.torque_balance;
        let band = tb.friction_torque + tb.friction_load_coefficient * force;
        let current = (tb.gear_gain * force + 0.9 * band) / tb.torque_constant;
        let (out, status, _) = run(&p, 800, |k, _| {
            // Slowing to a stop at `hold`; the current with a few mA of noise.
            let angle = hold - (hold - 16.0) * (1.0 - k.min(100) as f64 / 100.0).powi(2);
            let noise = (k % 7) as f64 * 1e-3;
            match k {
                0..100 => (angle, 10.0 + noise),
                300..400 => (f64::NAN, current + noise),
                _ => (angle, current + noise),
            }
        });
        let after = (p.fault.stuck_time / p.sample_period).ceil() as usize;
        assert_eq!(status[300 + after - 2], 0);
        assert_eq!(status[300 + after], status::ENCODER);
        assert_eq!(out[350].clamp_force, force);
        assert!(p.at_step(p.sample_period).at_rest.force(current) - force > 600.0);
        assert_eq!(out[350].status, SampleStatus::NonFinite);
        let clear = (p.fault.recovery_time / p.sample_period).round() as usize;
        assert_eq!(
            (status[400 + clear - 5], status[400 + clear + 5]),
            (status::ENCODER, 0)
        );
    }

    /// A run that starts at rest in contact (22 rad, the brake applied at power-up) and loses
    /// its encoder while the motor releases: the rotor releases to the contact angle, the
    /// output to 0 N (with the stop at the first angle shown it held the starting force).
    #[test]
    fn a_lost_encoder_in_a_release_from_a_start_in_contact_reads_no_force() {
        let p = EstimatorParams::DOCUMENTED;
        let (start, tb) = (22.0, p.torque_balance);
        let current = (tb.gear_gain * p.stiffness.input_force(start)) / tb.torque_constant;
        let (out, status, _) = run(&p, 1500, |k, _| {
            let noise = (k % 7) as f64 * 1e-3;
            match k {
                0..200 => (start, current + noise),
                _ => (f64::NAN, -5.0 + noise),
            }
        });
        assert_eq!(status[1499], status::ENCODER);
        assert!(out[0].clamp_force > 1000.0, "{}", out[0].clamp_force);
        assert_eq!(out[1499].clamp_force, 0.0);
    }

    /// A current dropout (NaN from samples 100-104) under a master that refreshes its inputs
    /// every 5th sample while the motor turns at 300 rad/s: no jump. (Tested after the held
    /// samples against one sample's bound, every 0.3 rad move was a jump: 29.4 rad removed.)
    #[test]
    fn held_samples_in_a_current_dropout_are_no_jump() {
        let p = EstimatorParams::DOCUMENTED;
        for start in 100..105 {
            let (_, status, detector) = run(&p, 600, |k, _| {
                // Fresh every sample until 50, then every 5th.
                let fresh = if k < 50 { k } else { k - k % 5 };
                let angle = 16.0 + 300.0 * fresh as f64 * 2e-4;
                let current = if k >= start {
                    f64::NAN
                } else {
                    20.0 + (fresh % 7) as f64 * 0.05
                };
                (angle, current)
            });
            assert_eq!(status[599], status::CURRENT, "{start}");
            assert_eq!(detector.angle_correction(), 0.0, "{start}");
        }
    }

    #[test]
    fn a_fit_at_one_step_allows_a_masters_jitter_not_a_cycle() {
        let mut fit = Fit::default();
        for k in 0..100 {
            // +-1 % of jitter on 0.2 ms.
            fit.add(1.0, 2.0, 3.0, 2e-4 * (1.0 + 0.01 * (k as f64 * 0.7).sin()));
        }
        assert!(fit.within(OFFSET_MAX_STEP));
        fit.add(1.0, 2.0, 3.0, 1e-3);
        assert!(!fit.within(GAIN_MAX_STEP));
    }

    #[test]
    fn a_jump_is_found_at_once_and_removed_from_the_angle() {
        let p = EstimatorParams::DOCUMENTED;
        let (clean, _, _) = run(&p, 600, |_, x| x);
        let (out, status, detector) =
            run(&p, 600, |k, x| if k >= 200 { (x.0 + 1.0, x.1) } else { x });
        assert_eq!(status[199], 0);
        assert_eq!(status[200], status::ENCODER);
        // The excess over the motion of one sample (0.008 rad here) is taken as the jump.
        assert!((detector.angle_correction() + 1.0).abs() < 0.01);
        // Cleared recovery_time (250 samples) after the jump; the stiffness model is back.
        assert_eq!((status[440], status[460]), (status::ENCODER, 0));
        let k = 599;
        assert!((out[k].stiffness - clean[k].stiffness).abs() < 0.01 * clean[k].stiffness);
    }

    /// A master that re-sends a sample, or refreshes its inputs every `n`-th step only (a
    /// slower sensor bus): angle and current repeated bit for bit, then the motion of the held
    /// steps at once. At 400 rad/s that is beyond the jump bound of one step (0.16 rad against
    /// 0.068 rad at 0.2 ms), yet no jump: the motor went on at its speed. Found as one, it was
    /// removed from the angle for good (44 % of such a run with fault_status set).
    #[test]
    fn samples_a_master_holds_are_no_jump() {
        let p = EstimatorParams::DOCUMENTED;
        let fast = |k: usize| (16.0 + 400.0 * k as f64 * 2e-4, 2.0 + (k % 7) as f64 * 0.05);
        for n in [2, 5] {
            let mut detector = FaultDetector::default();
            let (d, mut sensor) = (p.at_step(p.sample_period), VirtualSensor::new(&p));
            for k in 0..400 {
                // From the 20th sample on, once the motion's speed is known.
                let (a, i) = fast(if k < 20 { k } else { k - k % n });
                detector.step(&mut sensor, &p, &d, a, i);
                assert_eq!(detector.status(), 0, "every {n}-th step, sample {k}");
            }
            assert_eq!(detector.angle_correction(), 0.0);
        }
        // One sample sent twice.
        let mut detector = FaultDetector::default();
        let (d, mut sensor) = (p.at_step(p.sample_period), VirtualSensor::new(&p));
        for k in 0..400 {
            let (a, i) = fast(if k == 200 { 199 } else { k });
            detector.step(&mut sensor, &p, &d, a, i);
            assert_eq!(detector.status(), 0, "sample {k}");
        }
    }

    /// A rotor at 400 rad/s stopped within one step (an impact beyond `acceleration_limit`):
    /// the first step beyond the jump bound looks like a jump, the second, the same way,
    /// shows the motion outran the prediction. The first is given back: no lasting
    /// correction (kept, a wound-up loop's stop at 34 rad left the stiffness model 0.7 rad
    /// off for good).
    #[test]
    fn a_stop_beyond_the_acceleration_limit_leaves_no_correction() {
        let p = EstimatorParams::DOCUMENTED;
        let angle = |k: usize| {
            if k < 50 {
                40.0 - 0.08 * k as f64
            } else {
                36.08 + 0.003 * (1 + k % 3) as f64
            }
        };
        let mut corrections = Vec::new();
        let (d, mut sensor, mut detector) = (
            p.at_step(p.sample_period),
            VirtualSensor::new(&p),
            FaultDetector::default(),
        );
        for k in 0..100 {
            detector.step(&mut sensor, &p, &d, angle(k), input(k).1);
            corrections.push(detector.angle_correction());
        }
        // Stopped at sample 50: 0.089 rad short of the prediction (the bound 0.068 rad).
        assert!(
            (corrections[50] + 0.089).abs() < 1e-9,
            "{}",
            corrections[50]
        );
        assert!(corrections[51..].iter().all(|&c| c == 0.0));
    }

    /// A freeze too short to be found frozen (3 ms at 200 rad/s, driven by 30 A, in the air
    /// gap) shows when the angle catches up 0.6 rad, beyond the jump bound: an encoder fault,
    /// but no jump (judged one, the catch-up was removed from the angle for good), and the
    /// stiffness model until it clears.
    #[test]
    fn a_short_freeze_is_no_jump_when_the_angle_catches_up() {
        let p = EstimatorParams::DOCUMENTED;
        let fast = |k: usize| 2.0 + 200.0 * k as f64 * 2e-4;
        let (clean, _, _) = run(&p, 600, |k, _| (fast(k), 30.0 + (k % 7) as f64 * 0.05));
        let frozen = |k: usize, _| {
            let still = if (200..215).contains(&k) { 199 } else { k };
            (fast(still), 30.0 + (k % 7) as f64 * 0.05)
        };
        let (out, status, detector) = run(&p, 600, frozen);
        assert_eq!((status[214], status[215]), (0, status::ENCODER));
        assert_eq!(detector.angle_correction(), 0.0);
        assert!((215..465).all(|k| status[k] == status::ENCODER));
        assert!((215..465).all(|k| out[k].clamp_force == out[k].stiffness));
        // Cleared recovery_time (250 samples) after the catch-up.
        assert_eq!(status[470], 0);
        // The differentiator restarted at rest on the catch-up: the torque model leaves the
        // clean run's by 18.5 kN at most as it takes up the motion again (148 kN with the
        // catch-up's step in it), and the filter never restarts as diverged.
        let worst = (215..600)
            .map(|k| (out[k].torque - clean[k].torque).abs())
            .fold(0.0, f64::max);
        assert!(worst < 2e4, "{worst}");
        assert!(out.iter().all(|e| e.status == SampleStatus::Ok));
        let k = 599;
        assert!((out[k].stiffness - clean[k].stiffness).abs() < 1e-9 * clean[k].stiffness);
    }

    /// NaN angles for 5 ms while moving: the first speed after them spans the gap. (Taken over
    /// one step, 0.2 rad in 0.2 ms, the next sample's excess over that speed was a jump, and
    /// the next, without end: the correction grew by 0.2 rad a sample.) The encoder is lost
    /// from `stuck_time` into the gap until `recovery_time` after it, no jump found.
    #[test]
    fn the_motion_over_skipped_angles_is_no_jump() {
        let p = EstimatorParams::DOCUMENTED;
        let (clean, _, _) = run(&p, 600, |_, x| x);
        let gap = |k, x: (f64, f64)| {
            if (200..225).contains(&k) {
                (f64::NAN, x.1)
            } else {
                x
            }
        };
        let (out, status, detector) = run(&p, 600, gap);
        // One episode: from stuck_time (7.5 samples) into the gap to recovery_time (250
        // samples) after it.
        let first = status.iter().position(|&s| s != 0).unwrap();
        let last = status.iter().rposition(|&s| s != 0).unwrap();
        assert_eq!((first, last), (207, 224 + 250), "{status:?}");
        assert!(status[first..=last].iter().all(|&s| s == status::ENCODER));
        assert_eq!(detector.angle_correction(), 0.0);
        assert_eq!(out[599].stiffness, clean[599].stiffness);
    }

    #[test]
    fn a_nan_current_is_skipped_then_a_dropout_on_the_stiffness_model() {
        let p = EstimatorParams::DOCUMENTED;
        let (out, status, _) = run(&p, 500, |k, x| {
            if (100..200).contains(&k) {
                (x.0, f64::NAN)
            } else {
                x
            }
        });
        // stuck_time = 1.5 ms: 7 samples skipped (the estimate held), from the 8th on the
        // stiffness model, until recovery_time after the current is back.
        assert!(out[100..107]
            .iter()
            .all(|e| e.clamp_force == out[99].clamp_force));
        assert_eq!(status[106], 0);
        assert_eq!(status[107], status::CURRENT);
        assert!(out[107..200].iter().all(|e| e.clamp_force == e.stiffness));
        assert_eq!(out[150].status, SampleStatus::NonFinite);
        assert_eq!((status[200 + 240], status[200 + 260]), (status::CURRENT, 0));
    }

    #[test]
    fn an_exact_zero_at_rest_is_no_fault_until_the_motor_moves() {
        let p = EstimatorParams::DOCUMENTED;
        // A de-energised brake at rest, released: every input 0, one second.
        let (_, status, _) = run(&p, 5000, |_, _| (0.0, 0.0));
        assert!(status.iter().all(|&s| s == 0));
        // Stuck there, it shows once the motor moves (5 repeats at moving samples, and 3 ms).
        let moving = |k: usize| 0.02 * k.saturating_sub(2500) as f64;
        let (_, status, _) = run(&p, 3000, |k, _| (moving(k), 0.0));
        assert_eq!(status.iter().position(|&s| s != 0), Some(2505));
        let (_, status, _) = run(&p, 5000, |k, _| (0.0, if k < 10 { 0.5 } else { 2.0 }));
        assert_eq!(status[100], status::CURRENT, "stuck at 2 A at rest");
    }
}
