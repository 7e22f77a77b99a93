//! Every constant of the bench, in SI units, with its source.
//!
//! Sources are cited as: "published EMB models" (magnitudes collected from published EMB
//! simulation models, listed in docs/plant.md), "bench" (Section V of the method paper:
//! 200 W, 15,000 rpm four-pole PMSM of the maxon EC-4pole 30 class, 1,000 counts/turn encoder,
//! force sensor between the pads, 0.2 ms sampling), or "chosen for this bench" with the reason.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Load-dependent gear/screw friction of published EMB models \[N m/N\] (apply direction).
const PUBLISHED_LOAD_FRICTION: f64 = 2.86e-6;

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
    /// Supply (DC-link) voltage limit on |v_q| \[V\]: 12 V class (9-16 V), 24 V or 48 V board
    /// nets. Chosen for this bench: 24 V. With `ke` the no-load speed supply_voltage/ke is
    /// 1,106 rad/s (10.6 krpm), so the speed commands are capped below it
    /// ([`PlantParams::reachable_speed`]); the bench's 15,000 rpm need the 48 V class, for which
    /// the force gains, tuned at 24 V, would have to be retuned (a 5 kN step then overshoots).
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
    /// Gear-train gain gamma = p_s / (2 pi n_g) of Eq. (6) \[m\]: load torque Tl = gamma*F and
    /// pad travel x = gamma*theta per motor radian. Pure kinematics (screw lead p_s, gear ratio
    /// n_g), no efficiency in it: the losses are the load-dependent friction alone
    /// ([`PlantParams::load_friction`]). Source: published EMB models.
    pub gamma: f64,
    /// Lead angle alpha of the ball screw \[rad\]. Chosen for this bench: 3.04 deg, a 2 mm lead
    /// on a 12 mm screw (tan alpha = p_s / (pi d)).
    pub lead_angle: f64,
    /// Friction angle phi = atan(mu) of gear and screw, lumped on the screw \[rad\]. With
    /// `lead_angle` it gives the forward efficiency eta = tan(alpha)/tan(alpha + phi) and the
    /// backward efficiency eta' = tan(alpha - phi)/tan(alpha) <= eta (releasing is never more
    /// efficient than applying). Source: published EMB models: the default is the angle whose
    /// forward loss gamma*(1/eta - 1) equals the published 2.86e-6 N m/N (eta = 0.869).
    pub friction_angle: f64,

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
    /// 6.5 um (at 1 kN) to 16.5 um (at 5 kN) of pad travel (twice its bound
    /// `hysteresis_constant + hysteresis_fraction * F_e` over this stiffness), under one motor
    /// turn.
    pub hysteresis_stiffness: f64,
    /// Constant part of the hysteresis bound \[N\] (guide-pin and abutment friction, present
    /// from the first newton of contact): the bound is `hysteresis_constant +
    /// hysteresis_fraction * F_e`. Chosen for this bench (est.): 40 N.
    pub hysteresis_constant: f64,

    // ---------------------------------------------------------------- drifts of a real brake
    /// Wear of the pads \[m\] at the start, added to the wear accumulated by braking; stiffens
    /// the thinner pad. The encoder is zeroed at the released position at the start, so only
    /// wear beyond this value (braking, or a change during the run) opens the contact point.
    /// Tunable. Default 0 (new).
    pub pad_wear: f64,
    /// Pad wear per joule of friction work \[m/J\]. Chosen for this bench (est.): 6e-11 m/J,
    /// 3 um for the 50 kJ one front brake takes in a 50 km/h stop ("a few um per stop").
    pub wear_rate: f64,
    /// Thickness of the new pad's friction material \[m\]. Chosen for this bench (est.): 11 mm.
    pub pad_thickness: f64,
    /// Share of the pads in the caliper's compliance at 20 C, new \[1\]. Chosen for this bench
    /// (est.): 0.5 (pad compressibility and housing/yoke deflection of the same order).
    pub pad_compliance_share: f64,
    /// Increase of the pad compressibility per kelvin above 20 C \[1/K\]. Source: pad
    /// compressibility roughly doubles between 20 and 300 C (SAE brake colloquium data; Saric,
    /// Bab-Hadiashar, van der Walt 2009 for the direction): 1/280 per K.
    pub pad_compressibility_temperature: f64,
    /// Thermal expansion of disc and pads toward each other \[m/K\], closing the contact point.
    /// Chosen for this bench (est.): 0.36 um/K, about 0.1 mm at 300 C.
    pub thermal_expansion: f64,
    /// Random contact-point scatter from apply to apply, uniform half-width \[m\] (drawn while
    /// released). Chosen for this bench (est.): 15 um (+-10 to 20 um).
    pub contact_scatter: f64,
    /// Probability that a release while the vehicle moves (`vehicle_speed` > 0) ends with a
    /// knock-back (cornering pushing the pads back) \[1\]. Chosen for this bench (est.): 0.1.
    pub knock_back_probability: f64,
    /// Extra air gap of a knock-back, uniform in \[0.5, 1.5\] x this value, until the next
    /// release \[m\]. Chosen for this bench (est.): 0.2 mm (0.1 to 0.3 mm).
    pub knock_back_gap: f64,
    /// Disc thickness variation, peak to peak \[m\]: a clamp-force ripple at wheel frequency
    /// while the vehicle moves. Chosen for this bench (est.): 10 um.
    pub disc_thickness_variation: f64,
    /// Dynamic wheel radius \[m\] (wheel frequency = vehicle_speed / (2 pi r)). Chosen for this
    /// bench: 0.31 m (a 205/55 R16 tyre).
    pub wheel_radius: f64,
    /// Effective friction radius of the pads on the disc \[m\]. Chosen for this bench: 0.13 m
    /// (a 300 mm front disc).
    pub friction_radius: f64,
    /// Pad-disc friction coefficient mu \[1\]: braking torque 2 mu F r. Chosen for this bench:
    /// 0.4 (typical organic / low-metallic pads, 0.35-0.45).
    pub pad_friction: f64,

    // ---------------------------------------------------------------- thermal
    /// Ambient temperature \[C\], the start temperature of the motor winding. Tunable.
    /// Default 20 C.
    pub ambient_temperature: f64,
    /// Brake (disc + pads) temperature at the start \[C\]. Default 20 C, the default ambient.
    pub initial_brake_temperature: f64,
    /// Heat capacity of the lumped disc and pads \[J/K\]. Chosen for this bench (est.): 3,200
    /// J/K, a 7 kg cast-iron front disc; a 50 km/h stop then heats it by about 16 K.
    pub brake_heat_capacity: f64,
    /// Cooling time constant of disc and pads \[s\]. Source (est.): tens of seconds to minutes;
    /// 60 s.
    pub brake_cooling_tau: f64,
    /// Thermal resistance of the motor winding to ambient \[K/W\]. Chosen for this bench
    /// (est.): 4 K/W, the order of a 200 W EC-4pole 30 class motor's winding-to-ambient value.
    pub motor_thermal_resistance: f64,
    /// Thermal time constant of the motor winding \[s\]. Chosen for this bench (est.): 30 s.
    pub motor_thermal_tau: f64,
    /// Relative change of the torque and back-EMF constants per kelvin of winding temperature
    /// above 20 C \[1/K\]. Source (est.): about -0.1 %/K for NdFeB magnets.
    pub km_temperature: f64,
    /// Relative change of the winding resistance per kelvin above 20 C \[1/K\]. Source: copper,
    /// 0.393 %/K.
    pub resistance_temperature: f64,
    /// Relative change of the grease (Coulomb, stiction, viscous) friction per kelvin of the
    /// actuator (winding) temperature above 20 C, bounded to a factor \[0.3, 3\] \[1/K\].
    /// Chosen for this bench (est.): -0.3 %/K (thinner grease when hot).
    pub grease_temperature: f64,

    // ---------------------------------------------------------------- sensors
    /// Encoder counts per motor turn. Source: bench.
    pub encoder_counts: u32,
    /// Encoder zero error \[rad\]: the encoder reads theta + `encoder_offset` (a lost zero after a
    /// reset or a slipped index). Tunable. Default 0.
    pub encoder_offset: f64,
    /// Standard deviation of the current-sensor Gaussian noise \[A\]. Chosen for this bench:
    /// 0.05 A. Robustness knob.
    pub current_noise_std: f64,
    /// Constant q-axis current-sensor offset \[A\]. Default 0: the phase sensors' offsets show
    /// as `current_ripple` in the q axis, and their drift as `current_offset_drift`.
    /// Robustness knob.
    pub current_offset: f64,
    /// Drift of the q-axis current offset per kelvin of winding (sensor board) temperature above
    /// ambient \[A/K\]. Chosen for this bench (est.): 1 mA/K.
    pub current_offset_drift: f64,
    /// Amplitude of the ripple at the electrical frequency that phase-sensor offsets cause in
    /// the measured q current \[A\]. Chosen for this bench (est.): 0.03 A, offsets of about 0.1 %
    /// of the 40 A range.
    pub current_ripple: f64,
    /// Pole pairs of the motor (electrical angle = pole_pairs * theta). Source: bench (four-pole).
    pub pole_pairs: f64,
    /// Current ADC resolution \[bit\]. Chosen for this bench: 12 bit (LSB 19.5 mA over +-40 A).
    pub current_adc_bits: u32,
    /// Current ADC full scale, symmetric \[A\]. Chosen for this bench: +-40 A, above the
    /// current limit.
    pub current_adc_range: f64,
    /// Standard deviation of the force-sensor Gaussian noise \[N\]. Chosen for this bench: 8 N,
    /// under 0.1 % of full scale (the force sensor is the ground truth of tuning).
    pub force_noise_std: f64,
    /// First-order lag of the force sensor's amplifier and anti-alias filter \[s\] (0 to 5 ms).
    /// Chosen for this bench (est.): 1 ms, the fast end of 1-5 ms.
    pub force_sensor_tau: f64,
    /// Placement hysteresis of the force sensor as a fraction of the force \[1\]: the reading
    /// lags reversals by a play of this fraction (the method paper, Sec. I, on sensors between
    /// the pads). Chosen for this bench (est.): 0.5 %.
    pub force_sensor_hysteresis: f64,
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
    /// rounded down to 1,500 rad/s. The controller also caps every speed command at 90 % of the
    /// no-load speed supply_voltage/ke ([`PlantParams::reachable_speed`]), so a low supply
    /// (12 V class) saturates the command, not the voltage.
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
    /// Bandwidth of the angle-tracking observer that derives the speed loop's speed from the
    /// encoder \[rad/s\] (critically damped, second order). Chosen for this bench: 4,000 rad/s,
    /// about three times the speed-loop crossover.
    pub speed_observer_bandwidth: f64,
    /// Holding strategy inside `hold_band`: 0 = the PI loops as everywhere (they hunt inside
    /// the stiction band), 1 = dead band of the force loop (speed command 0, force integrator
    /// frozen: the speed loop stops the rotor and the current stays), 2 = the same, then a
    /// ramp-down of the q-current command at `hold_ramp_rate` until the force leaves the band
    /// (the least holding current). Default 0.
    pub hold_mode: u32,
    /// Force error inside which the hold modes 1 and 2 act \[N\]. Chosen for this bench: 60 N.
    pub hold_band: f64,
    /// Ramp-down rate of the q-current command in hold mode 2 \[A/s\]. Chosen for this bench:
    /// 20 A/s.
    pub hold_ramp_rate: f64,
    /// Force demand below which the controller is in clearance mode \[N\]. Chosen for this
    /// bench: 20 N.
    pub clearance_threshold: f64,
    /// Clearance-mode position gain \[(rad/s)/rad\]: speed command = -kp * encoder angle.
    /// Chosen for this bench.
    pub position_kp: f64,
    /// Clearance-mode speed-command limit \[rad/s\]. Chosen for this bench.
    pub release_speed_limit: f64,
    /// Speed-command limit while an encoder fault is reported \[rad/s\]: the force feedback
    /// of an estimator without the encoder is a model's (its rotor run on the current), so the
    /// rotor's kinetic energy, which would overshoot the force, is kept small. Chosen for this bench: 100
    /// rad/s.
    pub encoder_fault_speed_limit: f64,
    /// Minimum closing speed command while the fed-back force is below `approach_force`
    /// (fast gap closing for small demands) \[rad/s\]. Chosen for this bench.
    pub approach_speed: f64,
    /// Fed-back force below which the pads count as not yet in contact \[N\]: the approach
    /// speed applies (capped at half the demand) and the force integrator is frozen.
    /// Chosen for this bench.
    pub approach_force: f64,

    // ---------------------------------------------------------------- injected sensor fault
    /// Sensor fault injected into the readings ([`FaultKind`](crate::FaultKind) code): 0 none,
    /// 1 current stuck, 2 current offset, 3 current gain, 4 current NaN, 5 current zero,
    /// 6 encoder jump, 7 encoder stuck, 8 force sensor stuck, 9 force sensor offset. Default 0.
    pub fault_kind: u32,
    /// Onset of the fault \[s\]: active on \[`fault_start`, `fault_start` + `fault_duration`).
    pub fault_start: f64,
    /// Duration of the fault \[s\]. Default 1e9 s (to the end of any run).
    pub fault_duration: f64,
    /// Magnitude of the fault: A (current offset), factor (current gain), rad (encoder jump),
    /// N (force offset); unused by the other kinds. Default 1.
    pub fault_magnitude: f64,
}

impl Default for PlantParams {
    fn default() -> Self {
        let km = 21.7e-3;
        let gamma = 1.889e-5;
        let lead_angle = libm::atan(2e-3 / (PI * 12e-3));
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
            gamma,
            lead_angle,
            friction_angle: libm::atan(
                libm::tan(lead_angle) * (gamma + PUBLISHED_LOAD_FRICTION) / gamma,
            ) - lead_angle,
            coulomb_torque: 10.4e-3,
            stiction_torque: 14.9e-3,
            stribeck_speed: 10.0,
            viscous_coeff: 2.16e-5,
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
            hysteresis_constant: 40.0,
            pad_wear: 0.0,
            wear_rate: 6e-11,
            pad_thickness: 11e-3,
            pad_compliance_share: 0.5,
            pad_compressibility_temperature: 1.0 / 280.0,
            thermal_expansion: 0.36e-6,
            contact_scatter: 15e-6,
            knock_back_probability: 0.1,
            knock_back_gap: 0.2e-3,
            disc_thickness_variation: 10e-6,
            wheel_radius: 0.31,
            friction_radius: 0.13,
            pad_friction: 0.4,
            ambient_temperature: 20.0,
            initial_brake_temperature: 20.0,
            brake_heat_capacity: 3200.0,
            brake_cooling_tau: 60.0,
            motor_thermal_resistance: 4.0,
            motor_thermal_tau: 30.0,
            km_temperature: -1e-3,
            resistance_temperature: 3.93e-3,
            grease_temperature: -3e-3,
            encoder_counts: 1000,
            encoder_offset: 0.0,
            current_noise_std: 0.05,
            current_offset: 0.0,
            current_offset_drift: 1e-3,
            current_ripple: 0.03,
            pole_pairs: 2.0,
            current_adc_bits: 12,
            current_adc_range: 40.0,
            force_noise_std: 8.0,
            force_sensor_tau: 1e-3,
            force_sensor_hysteresis: 0.005,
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
            speed_observer_bandwidth: 4000.0,
            hold_mode: 0,
            hold_band: 60.0,
            hold_ramp_rate: 20.0,
            clearance_threshold: 20.0,
            position_kp: 30.0,
            release_speed_limit: 800.0,
            encoder_fault_speed_limit: 100.0,
            approach_speed: 300.0,
            approach_force: 100.0,
            fault_kind: 0,
            fault_start: 0.0,
            fault_duration: 1e9,
            fault_magnitude: 1.0,
        }
    }
}

impl PlantParams {
    /// Motor angle of first pad contact of the new, cold brake, theta_c = air_gap / gamma
    /// \[rad\] (the drifts move it: [`crate::Drift::contact_angle`]).
    pub fn contact_angle(&self) -> f64 {
        self.air_gap / self.gamma
    }

    /// Forward efficiency eta = tan(alpha) / tan(alpha + phi) and backward efficiency
    /// eta' = tan(alpha - phi) / tan(alpha) of the screw (`lead_angle`, `friction_angle`).
    pub fn efficiencies(&self) -> (f64, f64) {
        let t = libm::tan(self.lead_angle);
        (
            t / libm::tan(self.lead_angle + self.friction_angle),
            (libm::tan(self.lead_angle - self.friction_angle) / t).max(0.0),
        )
    }

    /// Load-dependent friction torque per newton of clamp force \[N m/N\], applying and
    /// releasing: gamma*(1/eta - 1) (the motor drives the load) and gamma*(1 - eta') (the load
    /// drives the motor).
    pub fn load_friction(&self) -> (f64, f64) {
        let (eta, eta_back) = self.efficiencies();
        (
            self.gamma * (1.0 / eta - 1.0),
            self.gamma * (1.0 - eta_back),
        )
    }

    /// Largest speed command the controller gives \[rad/s\]: `speed_limit`, capped at 90 % of
    /// the no-load speed supply_voltage/ke.
    pub fn reachable_speed(&self) -> f64 {
        self.speed_limit.min(0.9 * self.supply_voltage / self.ke)
    }

    /// Static elastic clamp force F_e at a motor angle \[N\]: zero inside the air gap, then
    /// `stiffness_scale * (k1*delta + k3*delta^3)` with delta = gamma*theta - air_gap.
    /// This is the characteristic curve without viscoelasticity and hysteresis.
    pub fn elastic_force(&self, motor_angle: f64) -> f64 {
        let delta = (self.gamma * motor_angle - self.air_gap).max(0.0);
        self.stiffness_scale * (self.k1 + self.k3 * delta * delta) * delta
    }
}
