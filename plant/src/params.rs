//! Every constant of the bench, in SI units, with its source.
//!
//! Sources are cited as: "published EMB models" (magnitudes collected from published EMB
//! simulation models, listed in docs/plant.md), "bench" (Section V of the method paper:
//! 200 W, 15,000 rpm four-pole PMSM of the maxon EC-4pole 30 class, 1,000 counts/turn encoder,
//! force sensor between the pads, 0.2 ms sampling), or "chosen for this bench" with the reason.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Physical, sensor and controller constants of the plant (SI units throughout).
///
/// The fields `stiffness_scale`, `friction_scale`, `air_gap`, `current_noise_std`,
/// `current_offset` and `noise_seed` are the variation knobs of a robustness study; the
/// controller gains are tuned for the defaults and are not rescaled by them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PlantParams {
    // ---------------------------------------------------------------- integration
    /// Fixed internal integration step \[s\]. Chosen for this bench: 10 us gives ~20 steps per
    /// electrical time constant L/R and 50 steps per period of the 2 kHz current-loop bandwidth.
    /// [`Plant::new`](crate::Plant::new) clamps it into \[1e-7, 1e-4\] (a non-finite value
    /// falls back to the default).
    pub dt: f64,

    // ---------------------------------------------------------------- motor, Eq. (1), (3)
    /// Motor torque constant k_m of Eq. (3) \[N m/A\]. Source: published EMB models.
    pub km: f64,
    /// Back-EMF constant \[V s/rad\] of the lumped q-axis equation (Eq. (1) with i_d = 0 and
    /// omega_r = P omega_m from Eq. (4)). Chosen for this bench: equal to `km` (SI, power-invariant
    /// lumped winding), so that the electrical power ke*omega*iq equals the shaft power Tm*omega.
    pub ke: f64,
    /// Winding resistance R of Eq. (1) \[ohm\]. Chosen for this bench: the order of the terminal
    /// resistance of a 200 W EC-4pole 30 class motor.
    pub resistance: f64,
    /// q-axis inductance L_q of Eq. (1) \[H\]. Chosen for this bench: the order of the terminal
    /// inductance of the same motor class; gives an electrical time constant L/R of 0.2 ms.
    pub inductance: f64,
    /// Supply (DC-link) voltage limit on |v_q| \[V\]. Chosen for this bench: 24 V winding version.
    /// With `ke` the no-load speed is about 1,100 rad/s, so the speed is voltage-limited below the
    /// 15,000 rpm rating.
    pub supply_voltage: f64,
    /// Amplitude of the position-periodic cogging torque \[N m\] (the force ripple of
    /// Section II.C). Chosen for this bench: 0.5 mN m, about 0.5 % of the ~0.1 N m continuous
    /// torque of the motor class.
    pub cogging_amplitude: f64,
    /// Cogging periods per mechanical turn. Chosen for this bench: 12 = lcm(4 poles, 6 slots).
    pub cogging_periods: f64,
    /// Rotor + gear + screw inertia J of Eq. (5), lumped on the motor side \[kg m^2\].
    /// Source: published EMB models.
    pub inertia: f64,

    // ---------------------------------------------------------------- transmission, Eq. (6)
    /// Gear-train gain gamma = p_s / (2 pi n_g eta) of Eq. (6) \[m\]: load torque Tl = gamma*F
    /// and pad travel x = gamma*theta per motor radian (ideal transmission; losses are in the
    /// friction terms). Source: published EMB models.
    pub gamma: f64,

    // ---------------------------------------------------------------- friction, Eq. (7)
    /// Coulomb friction torque T_c of Eq. (7) \[N m\]. Source: published EMB models.
    pub coulomb_torque: f64,
    /// Static (stiction) friction torque T_s of Eq. (7) \[N m\]. Source: published EMB models.
    pub stiction_torque: f64,
    /// Stribeck speed omega_s of Eq. (7) \[rad/s\]. Chosen for this bench: 10 rad/s on the motor
    /// side (about 0.2 mm/s of pad travel), so the Stribeck dip appears in the slow holds,
    /// ramps and reversals of braking, not during gap closing (hundreds of rad/s).
    pub stribeck_speed: f64,
    /// Viscous friction coefficient B_v of Eq. (7) \[N m s/rad\]. Source: published EMB models.
    pub viscous_coeff: f64,
    /// Load-dependent gear/screw friction while applying (omega > 0, closing) \[N m/N\], times
    /// the clamp force. Source: published EMB models.
    pub load_friction_apply: f64,
    /// Load-dependent gear/screw friction while releasing (omega < 0) \[N m/N\]. Chosen for this
    /// bench: 0.6 x the apply value, so that one friction coefficient cannot describe both
    /// directions (the error source of the torque-balance model).
    pub load_friction_release: f64,
    /// Karnopp stick band \[rad/s\]: below this speed the rotor sticks (omega = 0) while the
    /// driving torque stays below the breakaway torque. Chosen for this bench: 0.01 rad/s,
    /// below the 0.03-0.1 rad/s speed change that one step of breakaway friction produces
    /// (a rotor that friction would reverse within a step is stopped at 0 anyway).
    pub stick_speed_band: f64,
    /// Multiplies every friction term (Coulomb, stiction, viscous, load-dependent).
    /// Robustness knob, default 1.
    pub friction_scale: f64,

    // ---------------------------------------------------------------- caliper
    /// Pad clearance (air gap) in pad travel \[m\]; contact at theta_c = air_gap / gamma from the
    /// released position theta = 0. Chosen for this bench: 0.3 mm, the order of the running
    /// clearance of a released disc brake, giving theta_c = 15.9 rad (2.5 motor turns).
    pub air_gap: f64,
    /// Linear caliper stiffness k1 \[N/m\] of F_e = k1*delta + k3*delta^3. Chosen for this
    /// bench, with `k3`, so that F_e(0.35 mm) = 10.1 kN, the published maximum clamp force.
    pub k1: f64,
    /// Cubic caliper stiffness k3 \[N/m^3\]. Chosen for this bench (see `k1`).
    pub k3: f64,
    /// Multiplies `k1`, `k3` and `hysteresis_stiffness`. Robustness knob, default 1.
    pub stiffness_scale: f64,
    /// Relative gains g_i of the two quasi-linear viscoelastic (Maxwell) branches
    /// dF_i/dt = g_i dF_e/dt - F_i/tau_i. Chosen for this bench: 8 % and 5 %, so a position
    /// step overshoots the elastic force by 13 % and relaxes with two time constants.
    pub maxwell_gain: [f64; 2],
    /// Relaxation time constants tau_i of the two Maxwell branches \[s\]. Chosen for this bench:
    /// 0.05 s and 0.8 s, i.e. within one pulse of the ABS profile and within one hold of the
    /// stepwise profile (a relaxation with more than one time constant).
    pub maxwell_tau: [f64; 2],
    /// Bound of the elasto-plastic hysteresis force as a fraction of F_e. Chosen for this
    /// bench: 2.5 %.
    pub hysteresis_fraction: f64,
    /// Elastic stiffness of the elasto-plastic hysteresis element before it slips \[N/m\].
    /// Chosen for this bench: 2e7 N/m, so after a reversal the element changes sides within
    /// 2.5 um (at 1 kN) to 12.5 um (at 5 kN) of pad travel, under one motor turn.
    pub hysteresis_stiffness: f64,

    // ---------------------------------------------------------------- sensors
    /// Encoder counts per motor turn. Source: bench.
    pub encoder_counts: u32,
    /// Standard deviation of the current-sensor Gaussian noise \[A\]. Chosen for this bench:
    /// 0.05 A. Robustness knob.
    pub current_noise_std: f64,
    /// Current-sensor offset \[A\]. Chosen for this bench: 0.02 A. Robustness knob.
    pub current_offset: f64,
    /// Current ADC resolution \[bit\]. Chosen for this bench: 12 bit (LSB 19.5 mA over +-40 A).
    pub current_adc_bits: u32,
    /// Current ADC full scale, symmetric \[A\]. Chosen for this bench: +-40 A, above the
    /// current limit.
    pub current_adc_range: f64,
    /// Standard deviation of the force-sensor Gaussian noise \[N\]. Chosen for this bench: 8 N,
    /// under 0.1 % of full scale (the force sensor is the ground truth of tuning).
    pub force_noise_std: f64,
    /// Seed of the sensor-noise generator (ChaCha8). Robustness knob.
    pub noise_seed: u64,

    // ---------------------------------------------------------------- controller (bench: cascaded PI)
    /// Force PI proportional gain at the reference force \[(rad/s)/N\]. Chosen for this bench
    /// (tuning): loop crossover force_kp * dF_e/dtheta of about 160 rad/s, an eighth of the
    /// speed loop's; [`Plant`](crate::Plant) states the measured step response.
    pub force_kp: f64,
    /// Force PI integral gain \[(rad/s)/(N s)\]. Chosen for this bench (tuning): PI zero at
    /// force_ki/force_kp = 10 rad/s, well below the force-loop crossover.
    pub force_ki: f64,
    /// Clamp force at which the scheduled force gains equal `force_kp`, `force_ki` \[N\];
    /// elsewhere they scale with the inverse nominal caliper stiffness. Chosen for this bench:
    /// 5 kN, mid-range.
    pub force_gain_reference: f64,
    /// Force error below which the force integrator integrates \[N\]. Chosen for this bench:
    /// 200 N, so it removes small residual errors but does not wind up over a large step.
    pub force_integration_band: f64,
    /// Speed-command limit of the force loop \[rad/s\]. Source: bench (15,000 rpm = 1,571 rad/s),
    /// rounded down to 1,500 rad/s.
    pub speed_limit: f64,
    /// Speed PI proportional gain \[A/(rad/s)\]. Chosen for this bench: J*omega_c/km with a
    /// speed-loop crossover omega_c of about 1,250 rad/s (200 Hz).
    pub speed_kp: f64,
    /// Speed PI integral gain \[A/rad\]. Chosen for this bench: speed_kp * omega_c / 5.
    pub speed_ki: f64,
    /// q-current command limit \[A\]. Chosen for this bench: short-time peak current of the
    /// 200 W class; 0.65 N m of torque against 0.23 N m of load plus friction at 10 kN.
    pub current_limit: f64,
    /// Current-loop bandwidth omega_bw \[rad/s\]: Kp = L*omega_bw, Ki = R*omega_bw (pole-zero
    /// cancellation) plus back-EMF feed-forward. Source: published EMB models ("several kHz");
    /// 2 kHz chosen.
    pub current_bandwidth: f64,
    /// Force demand below which the controller is in clearance mode \[N\]. Chosen for this
    /// bench: 20 N.
    pub clearance_threshold: f64,
    /// Clearance-mode position gain \[(rad/s)/rad\]: speed command = -kp * encoder angle.
    /// Chosen for this bench.
    pub position_kp: f64,
    /// Clearance-mode speed-command limit \[rad/s\]. Chosen for this bench.
    pub release_speed_limit: f64,
    /// Minimum closing speed command while the fed-back force is below `approach_force`
    /// (fast gap closing for small demands) \[rad/s\]. Chosen for this bench.
    pub approach_speed: f64,
    /// Fed-back force below which the pads count as not yet in contact \[N\]: the approach
    /// speed applies (capped at half the demand) and the force integrator is frozen.
    /// Chosen for this bench.
    pub approach_force: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        let km = 21.7e-3;
        let inertia = 4.6e-6;
        let speed_crossover = 1250.0;
        let speed_kp = inertia * speed_crossover / km;
        Self {
            dt: 10e-6,
            km,
            ke: km,
            resistance: 0.2,
            inductance: 40e-6,
            supply_voltage: 24.0,
            cogging_amplitude: 0.5e-3,
            cogging_periods: 12.0,
            inertia,
            gamma: 1.889e-5,
            coulomb_torque: 10.4e-3,
            stiction_torque: 14.9e-3,
            stribeck_speed: 10.0,
            viscous_coeff: 2.16e-5,
            load_friction_apply: 2.86e-6,
            load_friction_release: 0.6 * 2.86e-6,
            stick_speed_band: 0.01,
            friction_scale: 1.0,
            air_gap: 0.3e-3,
            k1: 8e6,
            k3: 1.7e14,
            stiffness_scale: 1.0,
            maxwell_gain: [0.08, 0.05],
            maxwell_tau: [0.05, 0.8],
            hysteresis_fraction: 0.025,
            hysteresis_stiffness: 2e7,
            encoder_counts: 1000,
            current_noise_std: 0.05,
            current_offset: 0.02,
            current_adc_bits: 12,
            current_adc_range: 40.0,
            force_noise_std: 8.0,
            noise_seed: 1,
            force_kp: 0.2,
            force_ki: 2.0,
            force_gain_reference: 5000.0,
            force_integration_band: 200.0,
            speed_limit: 1500.0,
            speed_kp,
            speed_ki: speed_kp * speed_crossover / 5.0,
            current_limit: 30.0,
            current_bandwidth: 2.0 * PI * 2000.0,
            clearance_threshold: 20.0,
            position_kp: 30.0,
            release_speed_limit: 800.0,
            approach_speed: 300.0,
            approach_force: 100.0,
        }
    }
}

impl PlantParams {
    /// Motor angle of first pad contact, theta_c = air_gap / gamma \[rad\].
    pub fn contact_angle(&self) -> f64 {
        self.air_gap / self.gamma
    }

    /// Static elastic clamp force F_e at a motor angle \[N\]: zero inside the air gap, then
    /// `stiffness_scale * (k1*delta + k3*delta^3)` with delta = gamma*theta - air_gap.
    /// This is the characteristic curve without viscoelasticity and hysteresis.
    pub fn elastic_force(&self, motor_angle: f64) -> f64 {
        let delta = (self.gamma * motor_angle - self.air_gap).max(0.0);
        self.stiffness_scale * (self.k1 + self.k3 * delta * delta) * delta
    }
}
