//! Cascaded PI controller of the bench (Section V): force -> speed -> q-current -> voltage.
//!
//! All three loops run every internal step. Every integrator uses conditional integration
//! (it holds while its output is saturated and the error would push further into the limit)
//! and is itself bounded by its loop's output limit.
//! - Force loop (force feedback: the plant's force sensor or an external estimate): PI on
//!   demand - feedback, speed command limited to +-`speed_limit`. The plant from speed to force
//!   is an integrator, so a PI makes the loop type 2: to keep the integral from winding up over
//!   a large step (and unwinding through a long overshoot), the force integrator only
//!   integrates while |error| < `force_integration_band`. The plant's gain from speed to force
//!   is the caliper's incremental stiffness, which grows eightfold from contact to 9 kN, so both
//!   force gains are scheduled on the fed-back force (`Controller::stiffness_schedule`).
//!   Until the fed-back force reaches min(`approach_force`, demand / 2) the pads are taken as
//!   not in contact: the force integrator is frozen and the speed command is at least
//!   `approach_speed`, so small demands still close the air gap quickly.
//! - Clearance mode (force demand below `clearance_threshold`): the outer loop becomes a
//!   P position loop on the encoder angle toward theta = 0 (fully released), limited to
//!   +-`release_speed_limit`; the force integrator is reset.
//! - Speed loop on the speed of an angle-tracking observer on the encoder (critically damped,
//!   `speed_observer_bandwidth`; no real controller has the true speed): PI, q-current command
//!   limited to +-`current_limit`. Every speed command is limited to
//!   [`PlantParams::reachable_speed`].
//! - Holds (`hold_mode`): inside +-`hold_band` of the demand, 0 keeps the PI loops (they hunt
//!   inside the stiction band), 1 is a dead band of the force loop (speed command 0, force
//!   integrator frozen; the speed loop stops the rotor and its current then stays), 2 also
//!   ramps the q-current command down at `hold_ramp_rate` once the rotor stands, until the
//!   force leaves the band; the PI loops take over from the reached current.
//! - Current loop on the measured q-current: PI with Kp = L*omega_bw, Ki = R*omega_bw and
//!   back-EMF feed-forward ke*omega (Eq. (1)), voltage limited to +-`supply_voltage`.
//! - Encoder fault reported (`Measurements::encoder_fault`, e.g. an estimator's verdict): the
//!   speed loop runs on the back-EMF speed, Eq. (1) solved for omega from the voltage command
//!   and the measured current (low-passed at `speed_observer_bandwidth`), every speed command
//!   is limited to +-`encoder_fault_speed_limit`, and the observer's angle integrates that
//!   speed from its value when the report rises, which the clearance loop then uses; when the
//!   report clears, the observer restarts from the encoder's angle at the back-EMF speed.

use crate::params::PlantParams;
use serde::{Deserialize, Serialize};

/// Observed speed below which hold mode 2 counts the rotor as standing \[rad/s\].
const HOLD_STILL_SPEED: f64 = 1.0;

/// Which outer loop is active.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// Position loop to the released position theta = 0.
    #[default]
    Clearance,
    /// Force loop.
    Force,
}

/// Symmetric saturation that never panics (NaN passes through).
pub(crate) fn saturate(x: f64, limit: f64) -> f64 {
    let l = limit.abs();
    x.max(-l).min(l)
}

/// One Newton step on the nominal (unscaled) caliper curve k1*d + k3*d^3 = max(force, 0) for
/// the compression d \[m\]. The curve is convex and increasing, so from any d >= 0 the
/// iterates land above the root and then decrease monotonically to it; warm-started from the
/// previous step's estimate one step per control period tracks the fed-back force.
fn compression_step(p: &PlantParams, force: f64, d: f64) -> f64 {
    let f = force.max(0.0);
    let next = d - (p.k1 * d + p.k3 * d * d * d - f) / (p.k1 + 3.0 * p.k3 * d * d);
    next.max(0.0)
}

/// Nominal incremental stiffness dF_e/dtheta = gamma*(k1 + 3*k3*d^2) at compression d \[N/rad\].
fn nominal_stiffness(p: &PlantParams, d: f64) -> f64 {
    p.gamma * (p.k1 + 3.0 * p.k3 * d * d)
}

/// One PI with conditional-integration anti-windup; returns the saturated output.
fn pi(
    kp: f64,
    ki: f64,
    error: f64,
    integral: &mut f64,
    feed_forward: f64,
    limit: f64,
    dt: f64,
) -> f64 {
    let raw = kp * error + *integral + feed_forward;
    let out = saturate(raw, limit);
    let pushes_out = (raw > out && error > 0.0) || (raw < out && error < 0.0);
    if !pushes_out {
        *integral = saturate(*integral + ki * error * dt, limit);
    }
    out
}

/// The back-EMF speed: Eq. (1), `ke w = v - R i - L di/dt`, with the nominal R, L and ke,
/// through a first-order low-pass of bandwidth `speed_observer_bandwidth` (the derivative
/// taken as the current's distance to its own low-passed value).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct BackEmf {
    /// The low-passed `(v - R i)/ke` \[rad/s\].
    speed: f64,
    /// The low-passed current \[A\].
    current: f64,
}

impl BackEmf {
    /// One step with `raw = (v - R i)/ke`; returns the speed estimate \[rad/s\].
    fn step(&mut self, p: &PlantParams, raw: f64, current: f64, dt: f64) -> f64 {
        let w = p.speed_observer_bandwidth;
        let di_dt = w * (current - self.current);
        self.current += dt * di_dt;
        self.speed += dt * w * (raw - self.speed);
        self.speed - p.inductance / p.ke * di_dt
    }
}

/// Controller state (the three integrators, the mode and the last commands).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Controller {
    /// Nominal stiffness at `force_gain_reference` \[N/rad\].
    reference_stiffness: f64,
    /// [`PlantParams::reachable_speed`], the bound of every speed command \[rad/s\].
    speed_cap: f64,
    /// Nominal compression at the fed-back force, tracked by Newton steps \[m\].
    compression: f64,
    force_integral: f64,
    speed_integral: f64,
    current_integral: f64,
    /// Angle-tracking observer on the encoder: angle and speed estimates.
    observer_angle: f64,
    pub(crate) observer_speed: f64,
    /// The back-EMF speed estimate while an encoder fault is reported.
    back_emf: Option<BackEmf>,
    pub(crate) mode: Mode,
    pub(crate) speed_command: f64,
    pub(crate) current_command: f64,
}

/// Signals the controller reads at one grid point.
pub(crate) struct Measurements {
    pub(crate) force_demand: f64,
    pub(crate) force_feedback: f64,
    pub(crate) encoder_angle: f64,
    pub(crate) current: f64,
    /// The encoder is reported faulty: the controller runs on the back-EMF speed.
    pub(crate) encoder_fault: bool,
    /// The voltage command applied over the last step \[V\].
    pub(crate) voltage: f64,
}

impl Controller {
    /// Controller at rest (integrators empty, clearance mode).
    pub(crate) fn new(p: &PlantParams) -> Self {
        let reference = (0..100).fold(0.0, |d, _| compression_step(p, p.force_gain_reference, d));
        Self {
            reference_stiffness: nominal_stiffness(p, reference),
            speed_cap: p.reachable_speed(),
            compression: 0.0,
            force_integral: 0.0,
            speed_integral: 0.0,
            current_integral: 0.0,
            observer_angle: 0.0,
            observer_speed: 0.0,
            back_emf: None,
            mode: Mode::Clearance,
            speed_command: 0.0,
            current_command: 0.0,
        }
    }

    /// Force-loop gain schedule: the nominal stiffness at `force_gain_reference` over the one
    /// at the fed-back force, bounded to \[0.1, 10\], so the loop crossover stays near its
    /// value at the reference force over the whole (eightfold) stiffness range.
    fn stiffness_schedule(&mut self, p: &PlantParams, force_feedback: f64) -> f64 {
        self.compression = compression_step(p, force_feedback, self.compression);
        let ratio = self.reference_stiffness / nominal_stiffness(p, self.compression);
        ratio.clamp(0.1, 10.0)
    }

    /// One step of the angle-tracking observer: a critically damped second-order loop of
    /// bandwidth `speed_observer_bandwidth` from the encoder angle to the speed estimate.
    fn observe(&mut self, p: &PlantParams, encoder_angle: f64, dt: f64) -> f64 {
        let w = p.speed_observer_bandwidth;
        let error = encoder_angle - self.observer_angle;
        self.observer_angle += dt * (self.observer_speed + 2.0 * w * error);
        self.observer_speed += dt * w * w * error;
        self.observer_speed
    }

    /// One step of the back-EMF speed estimate, started on the first call after an unreported
    /// step from the unfiltered `(v - R i)/ke`.
    fn back_emf(&mut self, p: &PlantParams, voltage: f64, current: f64, dt: f64) -> f64 {
        let raw = (voltage - p.resistance * current) / p.ke;
        self.back_emf
            .get_or_insert(BackEmf {
                speed: raw,
                current,
            })
            .step(p, raw, current, dt)
    }

    /// Run the cascade once and return the q-axis voltage command.
    #[inline]
    pub(crate) fn update(&mut self, p: &PlantParams, m: &Measurements, dt: f64) -> f64 {
        let (speed, angle, limit) = if m.encoder_fault {
            let emf_speed = self.back_emf(p, m.voltage, m.current, dt);
            self.observer_speed = emf_speed;
            self.observer_angle += dt * emf_speed;
            let limit = self.speed_cap.min(p.encoder_fault_speed_limit);
            (emf_speed, self.observer_angle, limit)
        } else {
            if self.back_emf.take().is_some() {
                self.observer_angle = m.encoder_angle;
            }
            let speed = self.observe(p, m.encoder_angle, dt);
            (speed, m.encoder_angle, self.speed_cap)
        };
        let schedule = self.stiffness_schedule(p, m.force_feedback);
        let error = m.force_demand - m.force_feedback;
        let holding = p.hold_mode != 0
            && m.force_demand >= p.clearance_threshold
            && self.mode == Mode::Force
            && error.abs() < p.hold_band;
        if holding {
            // Inside the band the force loop commands standstill with its integrator frozen;
            // mode 2 then, once the rotor stands, ramps the current command down (the speed
            // integrator follows, so the speed loop resumes from the reached current).
            self.speed_command = 0.0;
            if p.hold_mode == 2 && speed.abs() < HOLD_STILL_SPEED {
                let ramp = p.hold_ramp_rate * dt;
                self.current_command -= saturate(self.current_command, ramp);
                self.speed_integral = self.current_command;
            } else {
                self.current_command = pi(
                    p.speed_kp,
                    p.speed_ki,
                    -speed,
                    &mut self.speed_integral,
                    0.0,
                    p.current_limit,
                    dt,
                );
            }
            return self.current_loop(p, m, speed, dt);
        }
        self.speed_command = if m.force_demand >= p.clearance_threshold {
            self.mode = Mode::Force;
            let kp = p.force_kp * schedule;
            if m.force_feedback < p.approach_force.min(0.5 * m.force_demand) {
                let u = saturate(kp * error + self.force_integral, limit);
                u.max(saturate(p.approach_speed, limit))
            } else {
                let ki = if error.abs() < p.force_integration_band {
                    p.force_ki * schedule
                } else {
                    0.0
                };
                pi(kp, ki, error, &mut self.force_integral, 0.0, limit, dt)
            }
        } else {
            self.mode = Mode::Clearance;
            self.force_integral = 0.0;
            saturate(-p.position_kp * angle, p.release_speed_limit.min(limit))
        };
        self.current_command = pi(
            p.speed_kp,
            p.speed_ki,
            self.speed_command - speed,
            &mut self.speed_integral,
            0.0,
            p.current_limit,
            dt,
        );
        self.current_loop(p, m, speed, dt)
    }

    /// The current loop: PI with back-EMF feed-forward at the observed speed.
    fn current_loop(&mut self, p: &PlantParams, m: &Measurements, speed: f64, dt: f64) -> f64 {
        pi(
            p.inductance * p.current_bandwidth,
            p.resistance * p.current_bandwidth,
            self.current_command - m.current,
            &mut self.current_integral,
            p.ke * speed,
            p.supply_voltage,
            dt,
        )
    }
}
