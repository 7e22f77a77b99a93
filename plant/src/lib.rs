//! Physics of an electro-mechanical brake (EMB) virtual test bench.
//!
//! A PMSM (q-axis dynamics, Eq. (1) and (3), plus cogging) drives the pads through a gear and
//! ball screw (Eq. (6)) against Eq. (7) friction with load-dependent, direction-dependent gear and
//! screw losses and Karnopp stick/slip; the caliper has an air gap, a cubic stiffness,
//! two-time-constant viscoelastic relaxation and hysteresis; the rotor obeys Eq. (5).
//! A cascaded force/speed/current PI controller closes the loop on the force sensor or on an
//! external force estimate. Sensors: encoder, current sensor, force sensor, all seeded.
//!
//! Constants and their sources: [`PlantParams`]. Braking profiles: [`profiles`].

mod caliper;
mod controller;
mod friction;
mod motor;
mod params;
pub mod profiles;
mod sensors;

pub use controller::Mode;
pub use params::PlantParams;
pub use profiles::Profile;

use caliper::Caliper;
use controller::{Controller, Measurements};
use motor::Motor;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sensors::Readings;
use serde::{Deserialize, Serialize};

/// Accepted range of the internal step \[s\]; `params.dt` is clamped into it.
const DT_RANGE: (f64, f64) = (1e-7, 1e-4);
/// Tolerance of the grid rule, in internal steps: wide enough for a master that accumulates
/// its communication time (`t += h` drifts by ~1e-10 s over 32 s of 0.2 ms steps), narrow
/// enough that no sensible communication point is rounded up to the next internal step.
const GRID_TOLERANCE: f64 = 1e-3;

/// Inputs, held constant over one [`Plant::advance`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// Clamp-force demand \[N\]; below `clearance_threshold` the brake releases to theta = 0.
    pub force_demand: f64,
    /// External force feedback \[N\] (e.g. an estimator's output), used when
    /// `use_external_feedback` is set.
    pub force_feedback: f64,
    /// Close the force loop on `force_feedback` instead of the plant's force sensor.
    pub use_external_feedback: bool,
}

/// Outputs at the last grid point reached.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outputs {
    /// Encoder angle, 1,000 counts per turn, zero at the released position \[rad\].
    pub motor_angle: f64,
    /// Measured q-axis current (noise, offset, ADC quantisation) \[A\].
    pub motor_current_q: f64,
    /// Rotor speed (the true speed, the one the speed loop uses) \[rad/s\].
    pub motor_speed: f64,
    /// Exact clamp force \[N\].
    pub clamp_force: f64,
    /// Force-sensor reading \[N\].
    pub clamp_force_sensor: f64,
}

/// True internal signals at the last grid point reached (ground truth for analysis).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Internals {
    /// Rotor angle theta \[rad\] (0 = released).
    pub motor_angle: f64,
    /// Rotor speed \[rad/s\].
    pub motor_speed: f64,
    /// True q-axis current \[A\].
    pub current_q: f64,
    /// q-axis voltage applied over the last step \[V\].
    pub voltage_q: f64,
    /// Electromagnetic torque km*i_q of Eq. (3) \[N m\].
    pub motor_torque: f64,
    /// Friction torque that acted over the last step (positive opposes closing) \[N m\].
    pub friction_torque: f64,
    /// Elastic caliper force F_e \[N\].
    pub elastic_force: f64,
    /// Sum of the viscoelastic branch forces \[N\].
    pub viscoelastic_force: f64,
    /// Hysteresis element force \[N\].
    pub hysteresis_force: f64,
    /// Speed command of the outer loop \[rad/s\].
    pub speed_command: f64,
    /// q-current command of the speed loop \[A\].
    pub current_command: f64,
    /// Active outer loop.
    pub mode: Mode,
}

/// The EMB plant with its controller and sensors.
///
/// State lives on the grid t_k = k*dt. Each internal step: the controller reads the sensor
/// readings at t_k; the q-current is advanced with the exact zero-order-hold solution of
/// Eq. (1); the speed with the new current by Eq. (5) and the friction step (semi-implicit);
/// the angle with the new speed (symplectic Euler); then the caliper at the new angle, and the
/// sensors are read at t_k+1 (noise drawn once per step).
///
/// Closed-loop performance with the default parameters (measured on the exact force):
/// 0 -> 5 kN demand step from the released position: 10-90 % rise time 12.6 ms, 90 % reached
/// 34 ms after the step (about 21 ms of it closing the air gap), overshoot 0.2 %, within 1 %
/// after 54 ms, steady-state error below 1 N. Small-signal force-loop bandwidth (-3 dB,
/// +-250 N sine): 32 Hz around 1 kN, 52 Hz around 5 kN, 45 Hz around 8 kN.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    params: PlantParams,
    /// Effective internal step (params.dt clamped into DT_RANGE).
    dt: f64,
    /// Grid index k of the current state, t = k*dt.
    step: u64,
    theta: f64,
    omega: f64,
    current: f64,
    voltage: f64,
    friction_torque: f64,
    motor: Motor,
    caliper: Caliper,
    controller: Controller,
    readings: Readings,
    rng: ChaCha8Rng,
}

impl Plant {
    /// Plant at rest at the released position theta = 0 (t = 0), noise seeded by
    /// `params.noise_seed`; the sensors are read once for t = 0.
    pub fn new(params: PlantParams) -> Self {
        let dt = if params.dt.is_finite() {
            params.dt.clamp(DT_RANGE.0, DT_RANGE.1)
        } else {
            PlantParams::default().dt
        };
        let mut rng = ChaCha8Rng::seed_from_u64(params.noise_seed);
        let readings = sensors::read(&params, &mut rng, 0.0, 0.0, 0.0);
        Self {
            motor: Motor::new(&params, dt),
            caliper: Caliper::new(&params, dt),
            controller: Controller::new(&params),
            params,
            dt,
            step: 0,
            theta: 0.0,
            omega: 0.0,
            current: 0.0,
            voltage: 0.0,
            friction_torque: 0.0,
            readings,
            rng,
        }
    }

    /// The parameters the plant was built with.
    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Advance with `inputs` held from the current time to `t_end`.
    ///
    /// Grid rule: the state lives on t_k = k*dt; this integrates every whole internal step
    /// whose end t_k+1 satisfies t_k+1 <= t_end + 1e-6*dt, and nothing else. Outputs are the
    /// sensor readings at the last grid point reached. Results therefore depend only on the
    /// grid points reached, never on how the caller splits time: advance(2e-4) with dt = 1e-5
    /// does 20 steps, exactly as advance(1e-4) followed by advance(2e-4). A `t_end` at or
    /// before the current time (or NaN) does nothing.
    pub fn advance(&mut self, t_end: f64, inputs: &Inputs) {
        let target = t_end / self.dt + GRID_TOLERANCE;
        // Float-to-int casts saturate, so huge targets are bounded and NaN maps to 0.
        let target = if target >= 1.0 {
            target.floor() as u64
        } else {
            0
        };
        while self.step < target {
            self.integrate_step(inputs);
        }
    }

    /// Grid time of the current state, k*dt \[s\].
    pub fn time(&self) -> f64 {
        self.step as f64 * self.dt
    }

    /// Sensor readings and exact force at the current grid point.
    pub fn outputs(&self) -> Outputs {
        Outputs {
            motor_angle: self.readings.angle,
            motor_current_q: self.readings.current,
            motor_speed: self.omega,
            clamp_force: self.caliper.force,
            clamp_force_sensor: self.readings.force,
        }
    }

    /// True internal signals at the current grid point.
    pub fn internals(&self) -> Internals {
        Internals {
            motor_angle: self.theta,
            motor_speed: self.omega,
            current_q: self.current,
            voltage_q: self.voltage,
            motor_torque: motor::torque(&self.params, self.current),
            friction_torque: self.friction_torque,
            elastic_force: self.caliper.elastic,
            viscoelastic_force: self.caliper.maxwell[0] + self.caliper.maxwell[1],
            hysteresis_force: self.caliper.hysteresis,
            speed_command: self.controller.speed_command,
            current_command: self.controller.current_command,
            mode: self.controller.mode,
        }
    }

    /// One internal step t_k -> t_k+1.
    fn integrate_step(&mut self, inputs: &Inputs) {
        let p = &self.params;
        let dt = self.dt;
        let measurements = Measurements {
            force_demand: inputs.force_demand,
            force_feedback: if inputs.use_external_feedback {
                inputs.force_feedback
            } else {
                self.readings.force
            },
            encoder_angle: self.readings.angle,
            speed: self.omega,
            current: self.readings.current,
        };
        self.voltage = self.controller.update(p, &measurements, dt);
        self.current = self
            .motor
            .current_step(p, self.current, self.voltage, self.omega);
        let force = self.caliper.force;
        // Eq. (5) with T_l = gamma*F (Eq. (6)); friction (Eq. (7) + load terms) in the step.
        let drive =
            motor::torque(p, self.current) + motor::cogging(p, self.theta) - p.gamma * force;
        let (omega, friction) = friction::speed_step(p, self.omega, drive, force, dt);
        self.omega = omega;
        self.friction_torque = friction;
        self.theta += dt * omega;
        self.caliper.update(p, self.theta);
        self.readings = sensors::read(
            p,
            &mut self.rng,
            self.theta,
            self.current,
            self.caliper.force,
        );
        self.step += 1;
    }
}
