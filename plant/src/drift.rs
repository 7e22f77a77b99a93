//! Drifts and events of a real brake: a lumped disc/pad thermal node driven by braking power,
//! a motor-winding node driven by copper losses, pad wear by friction work, contact-point
//! scatter and knock-back per release, disc thickness variation at wheel frequency, and what
//! they move: contact point, caliper stiffness, torque constant, winding resistance, grease
//! friction and current-sensor offset. The encoder is zeroed at the released position at
//! power-up (`Plant::new`), so the wear present then (`pad_wear`) only stiffens the pad; wear
//! from braking, or a `pad_wear` changed during the run, also opens the contact point.
//!
//! The slow states (temperatures, wear) advance every [`SLOW_PERIOD`] of internal steps from
//! the friction work and copper losses summed over the period, so the per-step cost is two
//! multiply-adds; the quantities they move are recomputed there too (one `exp` per period).

use crate::params::PlantParams;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Largest vehicle speed the drifts take \[m/s\] (360 km/h): a larger input counts as this,
/// so that no finite input overflows the braking power.
pub const MAX_VEHICLE_SPEED: f64 = 100.0;

/// Temperature at which every temperature coefficient is referred \[C\].
pub const REFERENCE_TEMPERATURE: f64 = 20.0;
/// Update period of the thermal and wear states \[s\].
pub const SLOW_PERIOD: f64 = 1e-3;

/// Parameters a master may change during a run (FMI variability `tunable`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tunables {
    /// Multiplies the caliper stiffness \[1\].
    pub stiffness_scale: f64,
    /// Pad wear before the wear accumulated by braking \[m\].
    pub pad_wear: f64,
    /// Encoder zero error: the encoder reads theta + encoder_offset \[rad\].
    pub encoder_offset: f64,
    /// Ambient temperature \[C\].
    pub ambient_temperature: f64,
}

impl Tunables {
    /// The tunable values of a parameter set.
    pub fn of(p: &PlantParams) -> Self {
        Self {
            stiffness_scale: p.stiffness_scale,
            pad_wear: p.pad_wear,
            encoder_offset: p.encoder_offset,
            ambient_temperature: p.ambient_temperature,
        }
    }

    /// Write the tunable values into a parameter set.
    pub(crate) fn apply(&self, p: &mut PlantParams) {
        p.stiffness_scale = self.stiffness_scale;
        p.pad_wear = self.pad_wear;
        p.encoder_offset = self.encoder_offset;
        p.ambient_temperature = self.ambient_temperature;
    }
}

/// The true drift states (ground truth for an adaptive estimator).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Drift {
    /// Lumped disc and pad temperature \[C\].
    pub brake_temperature: f64,
    /// Motor winding temperature \[C\].
    pub motor_temperature: f64,
    /// Total pad wear (`pad_wear` plus braking) \[m\].
    pub pad_wear: f64,
    /// Encoder angle of first pad contact of the current apply (every drift included) \[rad\].
    pub contact_angle: f64,
    /// Stiffness of the caliper relative to the nominal curve (`stiffness_scale`, pad
    /// temperature and wear) \[1\].
    pub stiffness_scale: f64,
}

/// Friction coefficients of the current temperature, used by every step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Friction {
    pub(crate) coulomb: f64,
    pub(crate) stiction: f64,
    pub(crate) viscous: f64,
    /// Load-dependent friction \[N m/N\], applying and releasing.
    pub(crate) load: (f64, f64),
}

/// Drift states and the quantities they move.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Drifts {
    pub(crate) tunables: Tunables,
    brake_temperature: f64,
    motor_temperature: f64,
    wear: f64,
    /// Total wear when the encoder was zeroed at the released position (power-up): only wear
    /// beyond it moves the contact point.
    zeroed_wear: f64,
    /// Contact-point offset of the current apply (scatter plus knock-back) \[m\].
    apply_offset: f64,
    /// Set while in contact; a release far enough from contact draws the next apply's offset.
    armed: bool,
    /// sin and cos of the wheel angle (rotation recurrence, renormalised every slow update).
    wheel: (f64, f64),
    /// cos and sin of the wheel angle increment per internal step, for `wheel_speed`.
    wheel_step: (f64, f64),
    wheel_speed: f64,
    /// Sums over the current slow period: clamp force * dt and i_q^2 * dt.
    force_dt: f64,
    current2_dt: f64,
    steps_per_period: u32,
    step_in_period: u32,
    /// Air gap of the current apply (every drift included) \[m\].
    pub(crate) gap: f64,
    /// Stiffness relative to the nominal curve.
    pub(crate) stiffness: f64,
    /// Torque and back-EMF constants, winding resistance at the winding temperature.
    pub(crate) km: f64,
    pub(crate) ke: f64,
    pub(crate) resistance: f64,
    pub(crate) friction: Friction,
    /// q-axis current-sensor offset (constant part plus thermal drift) \[A\].
    pub(crate) current_offset: f64,
    /// Disc thickness variation offset of the compression at this step \[m\].
    pub(crate) dtv: f64,
}

impl Drifts {
    pub(crate) fn new(p: &PlantParams, dt: f64) -> Self {
        let mut d = Self {
            tunables: Tunables::of(p),
            brake_temperature: p.initial_brake_temperature,
            motor_temperature: p.ambient_temperature,
            wear: 0.0,
            zeroed_wear: p.pad_wear.max(0.0),
            apply_offset: 0.0,
            armed: false,
            wheel: (0.0, 1.0),
            wheel_step: (1.0, 0.0),
            wheel_speed: 0.0,
            force_dt: 0.0,
            current2_dt: 0.0,
            steps_per_period: ((SLOW_PERIOD / dt).round() as u32).max(1),
            step_in_period: 0,
            gap: 0.0,
            stiffness: 1.0,
            km: p.km,
            ke: p.ke,
            resistance: p.resistance,
            friction: Friction::default(),
            current_offset: 0.0,
            dtv: 0.0,
        };
        d.derive(p);
        d
    }

    /// Total pad wear \[m\].
    fn total_wear(&self) -> f64 {
        (self.tunables.pad_wear + self.wear).max(0.0)
    }

    /// The moved quantities from the slow states (after a slow update or a tunable change).
    pub(crate) fn derive(&mut self, p: &PlantParams) {
        let t = &self.tunables;
        let hot_brake = self.brake_temperature - REFERENCE_TEMPERATURE;
        let hot_motor = self.motor_temperature - REFERENCE_TEMPERATURE;
        let worn = (self.total_wear() / p.pad_thickness).clamp(0.0, 0.9);
        // Pad compliance scales with its thickness and its compressibility; the rest does not.
        let pad = (1.0 - worn) * (1.0 + p.pad_compressibility_temperature * hot_brake).max(0.1);
        let compliance = p.pad_compliance_share * pad + (1.0 - p.pad_compliance_share);
        self.stiffness = t.stiffness_scale / compliance;
        self.gap = p.air_gap + (self.total_wear() - self.zeroed_wear) + self.apply_offset
            - p.thermal_expansion * hot_brake;
        let magnet = (1.0 + p.km_temperature * hot_motor).max(0.1);
        self.km = p.km * magnet;
        self.ke = p.ke * magnet;
        self.resistance = p.resistance * (1.0 + p.resistance_temperature * hot_motor).max(0.1);
        let grease = p.friction_scale * (1.0 + p.grease_temperature * hot_motor).clamp(0.3, 3.0);
        let (apply, release) = p.load_friction();
        self.friction = Friction {
            coulomb: grease * p.coulomb_torque,
            stiction: grease * p.stiction_torque,
            viscous: grease * p.viscous_coeff,
            load: (p.friction_scale * apply, p.friction_scale * release),
        };
        self.current_offset = p.current_offset
            + p.current_offset_drift * (self.motor_temperature - t.ambient_temperature);
    }

    /// Set the wheel speed for the coming steps (`vehicle_speed` \[m/s\]; its size, bounded
    /// to [`MAX_VEHICLE_SPEED`]: reversing brakes, heats and wears as driving forward does).
    pub(crate) fn set_vehicle_speed(&mut self, p: &PlantParams, speed: f64, dt: f64) {
        let speed = speed.abs().min(MAX_VEHICLE_SPEED);
        if speed != self.wheel_speed {
            self.wheel_speed = speed;
            let step = speed * dt / p.wheel_radius;
            self.wheel_step = (libm::cos(step), libm::sin(step));
        }
    }

    /// One internal step: sum the losses, turn the wheel, and every `SLOW_PERIOD` advance the
    /// thermal and wear states. Returns true when the slow states moved (the motor's step
    /// constants then follow the resistance).
    #[inline]
    pub(crate) fn step(&mut self, p: &PlantParams, force: f64, current: f64, dt: f64) -> bool {
        self.force_dt += force * dt;
        self.current2_dt += current * current * dt;
        if self.wheel_speed > 0.0 {
            let (s, c) = self.wheel;
            let (cs, sn) = self.wheel_step;
            self.wheel = (s * cs + c * sn, c * cs - s * sn);
            self.dtv = 0.5 * p.disc_thickness_variation * self.wheel.0;
        }
        self.step_in_period += 1;
        if self.step_in_period < self.steps_per_period {
            return false;
        }
        let period = f64::from(self.step_in_period) * dt;
        self.step_in_period = 0;
        let ambient = self.tunables.ambient_temperature;
        // Friction work on the disc: 2 mu F r_f per wheel radian, v / r_w radians per second.
        let work = 2.0 * p.pad_friction * p.friction_radius / p.wheel_radius
            * self.wheel_speed
            * self.force_dt;
        self.wear += p.wear_rate * work;
        self.brake_temperature += work / p.brake_heat_capacity
            - (self.brake_temperature - ambient) * period / p.brake_cooling_tau;
        let copper = self.resistance * self.current2_dt;
        let motor_capacity = p.motor_thermal_tau / p.motor_thermal_resistance;
        self.motor_temperature += copper / motor_capacity
            - (self.motor_temperature - ambient) * period / p.motor_thermal_tau;
        self.force_dt = 0.0;
        self.current2_dt = 0.0;
        let (s, c) = self.wheel;
        let norm = (s * s + c * c).sqrt();
        self.wheel = (s / norm, c / norm);
        self.derive(p);
        true
    }

    /// Contact-point events: while in contact the next release is armed; a release that has
    /// travelled back past half the air gap draws the next apply's scatter and, while the
    /// vehicle moves, possibly a knock-back.
    #[inline]
    pub(crate) fn contact_events(
        &mut self,
        p: &PlantParams,
        rng: &mut ChaCha8Rng,
        gamma_theta: f64,
        in_contact: bool,
    ) {
        if in_contact {
            self.armed = true;
        } else if self.armed && gamma_theta < 0.5 * p.air_gap {
            self.armed = false;
            let scatter = p.contact_scatter * (2.0 * rng.random::<f64>() - 1.0);
            let knock = rng.random::<f64>() < p.knock_back_probability;
            let size = p.knock_back_gap * (0.5 + rng.random::<f64>());
            self.apply_offset = scatter
                + if knock && self.wheel_speed > 0.0 {
                    size
                } else {
                    0.0
                };
            self.derive(p);
        }
    }

    /// The drift states, for the outputs.
    pub(crate) fn state(&self, p: &PlantParams) -> Drift {
        Drift {
            brake_temperature: self.brake_temperature,
            motor_temperature: self.motor_temperature,
            pad_wear: self.total_wear(),
            contact_angle: self.gap / p.gamma + self.tunables.encoder_offset,
            stiffness_scale: self.stiffness,
        }
    }
}
