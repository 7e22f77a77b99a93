//! Torque balance model, Eq. (8)-(10) of the method: the clamping force from the q-axis current
//! and the encoder, with friction handled by the apply/release principle.
//!
//! Eq. (9) says the friction torque has about the same magnitude and opposite signs when
//! applying and releasing; Eq. (10) averages the two so that it cancels. Online, only one of
//! the two is measured at a time, so the calibrated half-difference of apply and release torque
//! at the same force, `Tf(F) = friction_torque + friction_load_coefficient * F` (identified from
//! a slow apply/release ramp), is used as the friction term of Eq. (8) with the sign of the
//! motion: `F = (km*iq - J*th'' - s*Tf(F)) / gamma`, solved for F in closed form.
//!
//! Standstill: the friction torque of a resting screw can take any value inside the band, so its
//! sign is undefined. The sign factor `s` is `clamp(w / standstill_speed, -1, 1)`: at standstill
//! `s = 0` and the estimate is the middle of the apply/release band, which is Eq. (10) itself.
//! How far the sign of the quantised encoder's speed is trusted is calibrated (the calibration
//! crate's `calibrate`, candidates 5-1500 rad/s); on the virtual bench the GA-tuned filter is
//! best at 5 rad/s, by less than 1 % (docs/calibration.md).

use serde::{Deserialize, Serialize};

/// Constants of Eq. (8)-(10).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TorqueBalanceParams {
    /// Motor torque constant km of Eq. (3) [N m/A].
    pub torque_constant: f64,
    /// Lumped inertia J of Eq. (5) on the motor side [kg m^2].
    pub inertia: f64,
    /// Gear-train gain gamma of Eq. (6) [m].
    pub gear_gain: f64,
    /// Load-independent half-band of apply/release torque, Eq. (9) [N m].
    pub friction_torque: f64,
    /// Load-dependent half-band per newton of clamping force [N m/N].
    pub friction_load_coefficient: f64,
    /// Motor speed below which the motion direction counts as undefined [rad/s].
    pub standstill_speed: f64,
}

impl TorqueBalanceParams {
    /// The sign factor of Eq. (9)'s friction term at the motor speed `w`, `clamp(w /
    /// standstill_speed, -1, 1)`: 0 at standstill, +-1 in motion.
    #[inline]
    pub fn sign(&self, w: f64) -> f64 {
        (w / self.standstill_speed).clamp(-1.0, 1.0)
    }

    /// Eq. (8) with the friction term of Eq. (9): the force that balances the motor torque,
    /// given the motor speed `w` and acceleration `w_dot` from the encoder.
    #[inline]
    pub fn force(&self, current_q: f64, w: f64, w_dot: f64) -> f64 {
        let s = self.sign(w);
        let drive =
            self.torque_constant * current_q - self.inertia * w_dot - s * self.friction_torque;
        drive / (self.gear_gain + s * self.friction_load_coefficient)
    }

    /// [`TorqueBalanceParams::force`] at rest (`w = w_dot = 0`, Eq. 10) with its terms that do
    /// not depend on the current evaluated once.
    pub fn at_rest(&self) -> AtRest {
        let s = self.sign(0.0);
        AtRest {
            torque_constant: self.torque_constant,
            inertia_torque: self.inertia * 0.0,
            friction_torque: s * self.friction_torque,
            gain: self.gear_gain + s * self.friction_load_coefficient,
        }
    }
}

/// Eq. (8)-(10) at rest: the operations of [`TorqueBalanceParams::force`]`(i, 0, 0)` in its
/// order, those without the current done once, so that [`AtRest::force`] has its bits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AtRest {
    torque_constant: f64,
    inertia_torque: f64,
    friction_torque: f64,
    gain: f64,
}

impl AtRest {
    /// The force at rest for the q-axis current `current_q` [A].
    #[inline]
    pub fn force(&self, current_q: f64) -> f64 {
        (self.torque_constant * current_q - self.inertia_torque - self.friction_torque) / self.gain
    }
}

/// A critically damped second-order low-pass of bandwidth `w_c` in state-variable form,
/// `y'' = w_c^2 (u - y) - 2 w_c y'`, integrated with semi-implicit Euler over one substep.
/// Unity gain, delay about `2/w_c` at low frequencies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LowPass {
    value: f64,
    rate: f64,
}

impl LowPass {
    /// At rest on `value`.
    pub fn at(value: f64) -> Self {
        LowPass { value, rate: 0.0 }
    }

    /// The filtered signal `y`.
    #[inline]
    pub fn value(&self) -> f64 {
        self.value
    }

    /// At the steady state of following the ramp `u + slope t`: `y = u - 2 slope / w_c`,
    /// `y' = slope`.
    fn following(u: f64, slope: f64, bandwidth: f64) -> Self {
        LowPass {
            value: u - 2.0 * slope / bandwidth,
            rate: slope,
        }
    }

    /// Integrates over `dt` towards `u`; returns `(y', y'')`.
    #[inline]
    pub fn update(&mut self, u: f64, bandwidth: f64, dt: f64) -> (f64, f64) {
        let acceleration = bandwidth * (bandwidth * (u - self.value) - 2.0 * self.rate);
        self.rate += dt * acceleration;
        self.value += dt * self.rate;
        (self.rate, acceleration)
    }
}

/// The motion and current that Eq. (8) is evaluated on, all through the same low-pass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// Filtered motor angle [rad]: the encoder through the low-pass, delayed as the other terms.
    pub angle: f64,
    /// Motor speed `th'` [rad/s].
    pub speed: f64,
    /// Motor acceleration `th''` [rad/s^2].
    pub acceleration: f64,
    /// Filtered q-axis current [A].
    pub current: f64,
}

/// A causal differentiator of the quantised encoder angle: the [`LowPass`] of the angle gives
/// the speed and acceleration of Eq. (8), delayed by about `2/w_c`. The q-axis current runs
/// through the same low-pass, so the three terms of Eq. (8) carry the same delay: the filter is
/// linear, so Eq. (8) holds for the filtered signals and yields the filtered force. Without it
/// the current's acceleration torque would meet a late `J th''` and not cancel, which is the
/// largest error of the model in fast applies.
///
/// The low-pass is a continuous-time filter: an interval of `h` seconds between two samples
/// is integrated in `n` equal substeps ([`Differentiator::substeps`]), on the inputs
/// interpolated linearly from the previous sample to this one (the signals are continuous; a
/// held input would be a staircase of `h`). One substep of exactly `h` when `n = 1`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Differentiator {
    angle: LowPass,
    current: LowPass,
    /// The previous sample's inputs, `None` before the first.
    previous: Option<(f64, f64)>,
}

impl Differentiator {
    /// Feeds one sample of angle [rad] and current [A] taken `n * dt` seconds after the previous
    /// one. The first sample sets both filters at rest on it, so that a non-zero initial angle
    /// or current causes no transient.
    ///
    /// An interval longer than twice [`Differentiator::MEMORY_BANDWIDTHS`]` / w_c` is integrated
    /// over that last stretch only, from the filters' steady state on the interpolated inputs: what
    /// came before it is forgotten to below 1e-15, and the work stays bounded at any step.
    #[inline]
    pub fn update(&mut self, angle: f64, current: f64, bandwidth: f64, n: u32, dt: f64) -> Motion {
        let (angle_0, current_0) = *self.previous.get_or_insert_with(|| {
            self.angle = LowPass::at(angle);
            self.current = LowPass::at(current);
            (angle, current)
        });
        let span = f64::from(n) * dt;
        // `span > 2 memory`, without a division on the common path.
        let (n, dt, from) = if span * bandwidth > 2.0 * Self::MEMORY_BANDWIDTHS {
            let memory = Self::MEMORY_BANDWIDTHS / bandwidth;
            let dt = dt.min(Self::MAX_BANDWIDTH_SAMPLES / bandwidth);
            let n = (memory / dt).ceil();
            let from = 1.0 - n * dt / span;
            let slope = |x_0: f64, x: f64| (x - x_0) / span;
            self.angle = LowPass::following(
                angle_0 + from * (angle - angle_0),
                slope(angle_0, angle),
                bandwidth,
            );
            self.current = LowPass::following(
                current_0 + from * (current - current_0),
                slope(current_0, current),
                bandwidth,
            );
            (n as u32, dt, from)
        } else {
            (n, dt, 0.0)
        };
        for j in 1..n {
            let f = from + (1.0 - from) * (f64::from(j) / f64::from(n));
            self.angle
                .update(angle_0 + f * (angle - angle_0), bandwidth, dt);
            self.current
                .update(current_0 + f * (current - current_0), bandwidth, dt);
        }
        let motion = self.angle.update(angle, bandwidth, dt);
        self.current.update(current, bandwidth, dt);
        self.previous = Some((angle, current));
        Motion {
            angle: self.angle.value(),
            speed: motion.0,
            acceleration: motion.1,
            current: self.current.value(),
        }
    }

    /// The speed [rad/s] and the filtered current [A] of the last sample.
    #[inline]
    pub fn speed_and_current(&self) -> (f64, f64) {
        (self.angle.rate, self.current.value)
    }

    /// The filter states and the previous inputs, for a plausibility check of a stored state.
    pub fn numbers(&self) -> [f64; 6] {
        let (a, i) = self.previous.unwrap_or_default();
        [
            self.angle.value,
            self.angle.rate,
            self.current.value,
            self.current.rate,
            a,
            i,
        ]
    }

    /// The number of substeps of an interval `step`: `ceil(step / max_substep)`, at least 1, with a
    /// relative tolerance of 1e-9 so that a step a rounding error above a multiple of
    /// `max_substep` takes no extra substep. It depends on the step alone, never on the time.
    pub fn substeps(step: f64, max_substep: f64) -> u32 {
        ((step / max_substep) * (1.0 - 1e-9)).ceil().max(1.0) as u32
    }

    /// Largest `bandwidth * substep` for which the discretisation is stable and not
    /// oscillatory (the semi-implicit Euler poles stay real and inside the unit circle).
    pub const MAX_BANDWIDTH_SAMPLES: f64 = 0.5;

    /// The filters' memory in units of `1 / w_c`: a state is forgotten within it to
    /// `(1 + x) exp(-x)` = 2e-16 of its size (critically damped).
    pub const MEMORY_BANDWIDTHS: f64 = 40.0;
}

/// The substeps of one interval of a [`Rotor`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorSubsteps {
    n: u32,
    dt: f64,
    from: f64,
}

/// The motor and screw of Eq. (5)-(8) run forward from the q-axis current, where the encoder
/// says nothing (frozen or lost): `J th'' = km i - gamma F(th) - s Tf(F)`, the load `F(th)` the
/// stiffness model's curve at the angle, the friction `Tf(F)` of Eq. (9) against the motion, and
/// at rest a stiction band: the screw stays while `|km i - gamma F|` is within `Tf(F)`. The
/// lowest angle the encoder showed, or the contact angle if lower, is its stop: the model has
/// no viscous term, and a release on it alone overran the motor's released position by tens
/// of radians.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rotor {
    /// Motor angle [rad].
    pub angle: f64,
    /// Motor speed [rad/s].
    pub speed: f64,
    /// The current at the end of the last interval [A].
    pub current: f64,
    /// The lowest angle shown [rad].
    pub stop: f64,
}

impl Rotor {
    /// Longest substep [s]: the rotor's spring on the stiffness curve rings at 25-110 rad/s on
    /// the bench (0-30 kN), a few hundredths of a radian per substep.
    pub const MAX_SUBSTEP: f64 = 2e-4;

    /// Largest number of substeps of one interval: a longer interval is integrated over its
    /// last `MAX_SUBSTEPS` substeps only (0.1 s), so that the work stays bounded at any step.
    pub const MAX_SUBSTEPS: u32 = 500;

    /// The substeps of an interval of `span` seconds (> 0): their number and length, and the
    /// fraction of the interval before them (0 but beyond `MAX_SUBSTEPS`).
    pub fn substeps(span: f64) -> RotorSubsteps {
        let n = Differentiator::substeps(span, Self::MAX_SUBSTEP).min(Self::MAX_SUBSTEPS);
        let dt = (span / f64::from(n)).min(Self::MAX_SUBSTEP);
        RotorSubsteps {
            n,
            dt,
            from: 1.0 - f64::from(n) * dt / span,
        }
    }

    /// Integrates over an interval in the substeps `steps` ([`Rotor::substeps`]), the current
    /// linear from the last interval's end to `current`, with the clamp force and its slope
    /// over the angle, `load(angle)` [N, N/rad]. Semi-implicit Euler with the load's
    /// stiffening taken implicitly (linearised), so that a small inertia stays stable. It stops
    /// at the lower of its stop and `contact` (a run that starts in contact releases to it). A
    /// rotor that would leave `+-angle_limit` or turn non-finite (`inertia = 0` in free travel,
    /// a curve that softens) stays where it was, at rest.
    #[inline]
    pub fn advance(
        &mut self,
        p: &TorqueBalanceParams,
        load: impl Fn(f64) -> (f64, f64),
        current: f64,
        steps: &RotorSubsteps,
        contact: f64,
        angle_limit: f64,
    ) {
        let (n, dt, from) = (steps.n, steps.dt, steps.from);
        let stop = self.stop.min(contact);
        let start = self.angle;
        let current_0 = self.current;
        for j in 1..=n {
            let f = if n == 1 {
                1.0
            } else {
                from + (1.0 - from) * (f64::from(j) / f64::from(n))
            };
            let (force, slope) = load(self.angle);
            let drive =
                p.torque_constant * (current_0 + f * (current - current_0)) - p.gear_gain * force;
            let band = p.friction_torque + p.friction_load_coefficient * force.abs();
            // J (w' - w) = dt (drive - gamma k dt w' - friction), k the load's slope.
            let mass = p.inertia + dt * dt * p.gear_gain * slope.max(0.0);
            if self.speed == 0.0 {
                if drive.abs() > band {
                    self.speed = dt * (drive - band.copysign(drive)) / mass;
                }
            } else {
                let speed =
                    (p.inertia * self.speed + dt * (drive - band.copysign(self.speed))) / mass;
                // Friction stops the screw; it does not turn it back.
                self.speed = if speed * self.speed < 0.0 { 0.0 } else { speed };
            }
            self.angle += dt * self.speed;
            if self.angle < stop {
                (self.angle, self.speed) = (stop, 0.0);
            }
        }
        if !(self.angle.abs() <= angle_limit && self.speed.is_finite()) {
            self.rest_at(start);
        }
        self.current = current;
    }

    /// At rest at the first angle shown.
    pub fn at(angle: f64, current: f64) -> Self {
        Rotor {
            angle,
            speed: 0.0,
            current,
            stop: angle,
        }
    }

    /// The encoder read `angle` after `span` seconds of no count: the rotor set there, its
    /// speed corrected by half the prediction error over the span.
    #[inline]
    pub fn correct(&mut self, angle: f64, span: f64) {
        self.speed += 0.5 * (angle - self.angle) / span;
        self.angle = angle;
        self.stop = self.stop.min(angle);
    }

    /// At rest at `angle` (one shown or one it reached).
    #[inline]
    pub fn rest_at(&mut self, angle: f64) {
        self.angle = angle;
        self.speed = 0.0;
        self.stop = self.stop.min(angle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: TorqueBalanceParams = TorqueBalanceParams {
        torque_constant: 0.02,
        inertia: 1e-5,
        gear_gain: 2e-5,
        friction_torque: 0.01,
        friction_load_coefficient: 2e-6,
        standstill_speed: 10.0,
    };

    #[test]
    fn eq8_by_hand_while_applying_and_releasing() {
        // Applying (s = 1): (0.02*10 - 1e-5*100 - 0.01) / (2e-5 + 2e-6) = 0.189/2.2e-5.
        assert!((P.force(10.0, 50.0, 100.0) - 0.189 / 2.2e-5).abs() < 1e-9);
        // Releasing (s = -1): (0.2 - 0.001 + 0.01) / (2e-5 - 2e-6).
        assert!((P.force(10.0, -50.0, 100.0) - 0.209 / 1.8e-5).abs() < 1e-9);
    }

    #[test]
    fn standstill_gives_the_apply_release_average_of_eq10() {
        // s = 0: the friction term vanishes, (km*iq - J*w') / gamma.
        assert_eq!(P.force(10.0, 0.0, 0.0), 0.2 / 2e-5);
        // Half-way into the speed band, half the friction.
        assert!((P.force(10.0, 5.0, 0.0) - 0.195 / 2.1e-5).abs() < 1e-9);
    }

    #[test]
    fn differentiator_recovers_speed_and_acceleration_of_a_parabola_and_delays_the_current_alike() {
        let (ts, wc) = (2e-4, 300.0);
        let mut d = Differentiator::default();
        let mut last = (0.0, 0.0, 0.0);
        for k in 0..20_000 {
            let t = k as f64 * ts;
            let m = d.update(3.0 + 5.0 * t * t, 2.0 + t, wc, 1, ts);
            last = (m.speed, m.acceleration, m.current);
        }
        let t_end = 19_999.0 * ts;
        // Speed lags by about 2/wc; acceleration settles on 10.
        assert!(
            (last.0 - 10.0 * (t_end - 2.0 / wc)).abs() < 0.05,
            "{last:?}"
        );
        assert!((last.1 - 10.0).abs() < 1e-3, "{last:?}");
        // The current, a ramp, through the same filter: delayed by 2/wc less one sample (the
        // semi-implicit Euler discretisation).
        assert!(
            (last.2 - (2.0 + t_end - (2.0 / wc - ts))).abs() < 1e-9,
            "{last:?}"
        );
    }

    #[test]
    fn an_interval_beyond_the_filters_memory_integrates_its_end_only() {
        // 0.5 s between two samples of a ramp at 600 rad/s (memory 67 ms): the last stretch
        // from the steady state gives what 2500 substeps over the whole interval give.
        let (wc, dt) = (600.0, 2e-4);
        let (mut whole, mut tail) = (Differentiator::default(), Differentiator::default());
        for d in [&mut whole, &mut tail] {
            d.update(10.0, 1.0, wc, 1, dt);
        }
        let mut reference = whole;
        for k in 1..=2500 {
            let f = f64::from(k) / 2500.0;
            reference.angle.update(10.0 + f * 40.0, wc, dt);
            reference.current.update(1.0 + f * 2.0, wc, dt);
        }
        let m = tail.update(50.0, 3.0, wc, 2500, dt);
        assert!(
            (m.speed - reference.angle.rate).abs() < 1e-9 * 80.0,
            "{m:?}"
        );
        assert!((m.angle - reference.angle.value).abs() < 1e-9, "{m:?}");
        assert!((m.current - reference.current.value).abs() < 1e-9, "{m:?}");
        // Any interval, however long, in bounded work: the ramp's speed, finite.
        let m = whole.update(50.0, 3.0, wc, u32::MAX, 1e300 / f64::from(u32::MAX));
        assert!(m.speed.is_finite() && m.acceleration.is_finite(), "{m:?}");
        assert_eq!((m.angle, m.current), (50.0, 3.0));
    }

    /// A contact angle beyond every angle of the tests.
    const NO_CONTACT: f64 = f64::INFINITY;

    /// `r` over `span` seconds to `current` against a constant load `force`, within `limit`.
    fn run(r: &mut Rotor, force: f64, current: f64, span: f64, contact: f64, limit: f64) {
        r.advance(
            &P,
            |_| (force, 0.0),
            current,
            &Rotor::substeps(span),
            contact,
            limit,
        );
    }

    #[test]
    fn the_rotor_accelerates_against_friction_and_sticks_inside_the_band() {
        // In the air gap (no load) 10 A drive (0.2 - 0.01) N m against the friction: the
        // acceleration 1.9e4 rad/s^2, exact for the speed over 10 ms.
        let mut r = Rotor {
            current: 10.0,
            ..Rotor::default()
        };
        run(&mut r, 0.0, 10.0, 1e-2, NO_CONTACT, 1e4);
        assert!((r.speed - 190.0).abs() < 1e-9, "{r:?}");
        // Against a 9 kN load (0.18 N m, band 0.01 + 0.018 N m) 10 A stays at rest.
        let mut r = Rotor {
            angle: 3.0,
            current: 10.0,
            ..Rotor::default()
        };
        run(&mut r, 9000.0, 10.0, 1e-2, NO_CONTACT, 1e4);
        assert_eq!((r.angle, r.speed), (3.0, 0.0));
        // Released at 50 rad/s, friction (1e3 rad/s^2) stops it within 50 ms; it does not
        // turn it back.
        let mut r = Rotor {
            speed: 50.0,
            ..Rotor::default()
        };
        run(&mut r, 0.0, 0.0, 1e-2, NO_CONTACT, 1e4);
        assert!((r.speed - 40.0).abs() < 1e-9, "{r:?}");
        run(&mut r, 0.0, 0.0, 5e-2, NO_CONTACT, 1e4);
        assert_eq!(r.speed, 0.0);
        // Any interval in bounded work: its last 0.1 s, 1.9e4 rad/s^2 for 0.1 s; a rotor that
        // would run beyond the limit stays.
        let mut r = Rotor {
            current: 10.0,
            ..Rotor::default()
        };
        run(&mut r, 0.0, 10.0, 1e300, NO_CONTACT, 1e4);
        assert!((r.speed - 1900.0).abs() < 1e-9, "{r:?}");
        let mut r = Rotor {
            current: 10.0,
            ..Rotor::default()
        };
        run(&mut r, 0.0, 10.0, 1e300, NO_CONTACT, 10.0);
        assert_eq!((r.angle, r.speed), (0.0, 0.0));
        // Driven back, it stops at the lowest angle shown and starts from there.
        let mut r = Rotor::at(2.0, -10.0);
        r.correct(1.5, 1e-3);
        run(&mut r, 0.0, -10.0, 1e-2, NO_CONTACT, 1e4);
        assert_eq!((r.angle, r.speed), (1.5, 0.0));
        run(&mut r, 0.0, 10.0, 1e-2, NO_CONTACT, 1e4);
        assert!(r.angle > 1.5 && r.speed > 0.0, "{r:?}");
        // A run that starts in contact, at 25 rad, releases to the contact angle.
        let mut r = Rotor::at(25.0, -10.0);
        r.advance(&P, |_| (0.0, 0.0), -10.0, &Rotor::substeps(0.1), 18.0, 1e4);
        assert_eq!((r.angle, r.speed), (18.0, 0.0));
    }

    #[test]
    fn differentiator_starts_at_rest_on_the_first_sample() {
        let mut d = Differentiator::default();
        let m = d.update(42.0, 3.5, 300.0, 1, 2e-4);
        assert_eq!((m.speed, m.acceleration, m.current), (0.0, 0.0, 3.5));
    }

    #[test]
    fn a_long_step_on_a_continuous_signal_matches_short_steps() {
        // A ramp sampled every 1 ms: substeps of 0.2 ms on the interpolated input are the
        // 0.2 ms filter on the ramp's own samples, up to rounding; a step held without
        // interpolation would lag by half a step.
        let (wc, ts) = (1000.0, 2e-4);
        let (mut short, mut long) = (Differentiator::default(), Differentiator::default());
        let signal = |t: f64| (50.0 * t, 3.0 + 20.0 * t);
        let (mut s, mut l) = (
            short.update(0.0, 3.0, wc, 1, ts),
            long.update(0.0, 3.0, wc, 5, ts),
        );
        for k in 1..=500 {
            s = short.update(signal(k as f64 * ts).0, signal(k as f64 * ts).1, wc, 1, ts);
            if k % 5 == 0 {
                let (a, i) = signal(k as f64 * ts);
                l = long.update(a, i, wc, 5, ts);
            }
        }
        assert!((s.speed - l.speed).abs() < 1e-9 * s.speed, "{s:?} {l:?}");
        assert!(
            (s.current - l.current).abs() < 1e-9 * s.current,
            "{s:?} {l:?}"
        );
        assert_eq!(Differentiator::substeps(1e-3, ts), 5);
        assert_eq!(Differentiator::substeps(ts, ts), 1);
        assert_eq!(Differentiator::substeps(5e-5, ts), 1);
        assert_eq!(Differentiator::substeps(2.0000001e-4, ts), 2);
    }
}
