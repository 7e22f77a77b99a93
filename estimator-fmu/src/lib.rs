//! The estimator as an FMU model: its variable table and its step. The C side is the shared
//! glue (`fmi2`); the cdylib in `fmus/estimator` exports it as `EmbForceEstimator`.

use fmi2::{DefaultExperiment, Logger, Model, ModelInfo, Status, Variability, Variable};
use serde::{Deserialize, Serialize};

use emb_force::estimator::{Estimate, EstimatorParams, SampleStatus, VirtualSensor};

/// The equations section of `documentation/index.html`.
pub const EQUATIONS_HTML: &str = r#"<h2>Equations</h2>
<p>Equation numbers are those of the method (Bae, Eum, Lee: <i>Hybrid Genetic Algorithm and Kalman
Filter Approach to Estimate the Clamping Force of Electro-Mechanical Brake</i>). Every
<code>sample_period</code> of simulated time, on the inputs held over the communication step:</p>
<ol>
<li>Dynamic stiffness model, Eq. (14): <code>F_s(k) = a3*th^3 + a2*th^2 + a1*th + a0*F_s(k-1)</code>,
  with <code>th = max(motor_angle - contact_angle, 0)</code>.</li>
<li>Encoder differentiator (bandwidth <code>w_c</code>, critically damped):
  <code>p'' = w_c^2 (motor_angle - p) - 2 w_c p'</code> gives speed <code>w = p'</code> and acceleration <code>w' = p''</code>;
  <code>motor_current_q</code> through the same low-pass gives <code>i_f</code>, so all terms of Eq. (8) carry the same delay.</li>
<li>Torque balance model, Eq. (8)-(10): <code>F_t = (km*i_f - J*w' - s*Tf0) / (gamma + s*Tf1)</code>, friction half-band
  <code>Tf(F) = Tf0 + Tf1*F</code> from the apply/release principle, sign <code>s = clamp(w/standstill_speed, -1, 1)</code>
  (0 at standstill: the apply/release average of Eq. (10)).</li>
<li>Kalman filter, Eq. (15)-(21) with <code>A = a0</code>, <code>B*u = a3*th^3 + a2*th^2 + a1*th</code>, <code>H = 1</code>, <code>z = F_t</code>:
  <code>x- = a0*x + B*u</code>, <code>P- = a0^2*P + Q</code> (18), <code>K = P-/(P- + R)</code> (17),
  <code>x = x- + K*(z - x-)</code> (16), <code>P = (1 - K)*P-</code> (19).</li>
</ol>
<p>A sample with a NaN/infinite input, or one beyond <code>angle_limit</code>/<code>current_limit</code>, is skipped:
the state is untouched, the outputs hold, <code>estimator_status</code> says why and <code>fmi2DoStep</code> returns fmi2Warning.</p>
"#;

/// The FMU's start values: [`EstimatorParams::DOCUMENTED`] with whatever parameter file
/// `./build-fmu --params` named in `EMB_FORCE_PARAMS` at compile time (see `build.rs`).
pub fn baked_params() -> EstimatorParams {
    include!(concat!(env!("OUT_DIR"), "/baked_params.rs"))
}

/// Inputs, parameters and the estimator state of one instance.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EstimatorFmu {
    motor_angle: f64,
    motor_current_q: f64,
    params: EstimatorParams,
    sensor: VirtualSensor,
    /// Time of sample 0 and the number of samples processed since.
    start_time: f64,
    samples: u64,
}

impl Default for EstimatorFmu {
    fn default() -> Self {
        let params = baked_params();
        EstimatorFmu {
            motor_angle: 0.0,
            motor_current_q: 0.0,
            params,
            sensor: VirtualSensor::new(&params),
            start_time: 0.0,
            samples: 0,
        }
    }
}

impl EstimatorFmu {
    fn out(&self) -> &Estimate {
        self.sensor.estimate()
    }

    /// The parameters as currently set.
    pub fn params(&self) -> &EstimatorParams {
        &self.params
    }
}

const FIXED: Variability = Variability::Fixed;
const TUNABLE: Variability = Variability::Tunable;
const ANY: (Option<f64>, Option<f64>) = (None, None);
const POSITIVE: (Option<f64>, Option<f64>) = (Some(f64::MIN_POSITIVE), None);
const NON_NEGATIVE: (Option<f64>, Option<f64>) = (Some(0.0), None);

type V = Variable<EstimatorFmu>;

impl Model for EstimatorFmu {
    const INFO: ModelInfo = ModelInfo {
        model_name: "EmbForceEstimator",
        model_identifier: "EmbForceEstimator",
        description: "Virtual clamping-force sensor of an electro-mechanical brake: dynamic stiffness and torque balance models fused by a Kalman filter",
        version: env!("CARGO_PKG_VERSION"),
        state_version: 1,
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 32.0, step_size: 2e-4 },
    };

    #[rustfmt::skip]
    const VARIABLES: &'static [V] = &[
        V::real_input(0, "motor_angle", "rad", "Encoder angle of the motor, zero at the fully released position", |m| m.motor_angle, |m, v| m.motor_angle = v),
        V::real_input(1, "motor_current_q", "A", "Measured q-axis current of the motor", |m| m.motor_current_q, |m, v| m.motor_current_q = v),
        V::real_output(10, "clamp_force", "N", "Fused clamping-force estimate x(k|k), Eq. (16)", |m| m.out().clamp_force),
        V::real_output(11, "clamp_force_stiffness", "N", "Dynamic stiffness model alone, Eq. (14)", |m| m.out().stiffness),
        V::real_output(12, "clamp_force_torque", "N", "Torque balance model alone, Eq. (8)-(10): the measurement z(k)", |m| m.out().torque),
        V::real_output(13, "kalman_gain", "", "Kalman gain K(k), Eq. (17) [1]", |m| m.out().gain),
        V::real_output(14, "error_covariance", "N2", "Error covariance P(k|k), Eq. (19)", |m| m.out().covariance),
        V::real_output(15, "innovation", "N", "Innovation z(k) - x(k|k-1), Eq. (16)", |m| m.out().innovation),
        V::integer_output(16, "estimator_status", "0 = last sample used; 1 = an input was NaN/Inf, 2 = an input beyond angle_limit/current_limit (sample skipped, estimate held); 3 = singular update", |m| m.out().status as i32),
        V::real_parameter(100, "stiffness_a3", "N/rad3", FIXED, ANY, "alpha_3 of Eq. (14)", |m| m.params.stiffness.a3, |m, v| m.params.stiffness.a3 = v),
        V::real_parameter(101, "stiffness_a2", "N/rad2", FIXED, ANY, "alpha_2 of Eq. (14)", |m| m.params.stiffness.a2, |m, v| m.params.stiffness.a2 = v),
        V::real_parameter(102, "stiffness_a1", "N/rad", FIXED, ANY, "alpha_1 of Eq. (14)", |m| m.params.stiffness.a1, |m, v| m.params.stiffness.a1 = v),
        V::real_parameter(103, "stiffness_a0", "", FIXED, ANY, "alpha_0 of Eq. (14), the transition A of Eq. (20) [1]", |m| m.params.stiffness.a0, |m, v| m.params.stiffness.a0 = v),
        V::real_parameter(104, "contact_angle", "rad", FIXED, ANY, "Motor angle where the pads touch the disc; Eq. (14) uses the angle past it", |m| m.params.stiffness.contact_angle, |m, v| m.params.stiffness.contact_angle = v),
        V::real_parameter(110, "torque_constant", "N.m/A", FIXED, POSITIVE, "Motor torque constant km, Eq. (3)", |m| m.params.torque_balance.torque_constant, |m, v| m.params.torque_balance.torque_constant = v),
        V::real_parameter(111, "inertia", "kg.m2", FIXED, NON_NEGATIVE, "Lumped inertia J on the motor side, Eq. (5)", |m| m.params.torque_balance.inertia, |m, v| m.params.torque_balance.inertia = v),
        V::real_parameter(112, "gear_gain", "m", FIXED, POSITIVE, "Gear-train gain gamma, Eq. (6)", |m| m.params.torque_balance.gear_gain, |m, v| m.params.torque_balance.gear_gain = v),
        V::real_parameter(113, "friction_torque", "N.m", FIXED, NON_NEGATIVE, "Load-independent half-band of apply/release torque, Eq. (9)", |m| m.params.torque_balance.friction_torque, |m, v| m.params.torque_balance.friction_torque = v),
        V::real_parameter(114, "friction_load_coefficient", "m", FIXED, NON_NEGATIVE, "Load-dependent half-band of apply/release torque per newton [N.m/N], Eq. (9)", |m| m.params.torque_balance.friction_load_coefficient, |m, v| m.params.torque_balance.friction_load_coefficient = v),
        V::real_parameter(115, "standstill_speed", "rad/s", FIXED, POSITIVE, "Speed below which the friction sign of Eq. (9) fades to 0 (standstill)", |m| m.params.torque_balance.standstill_speed, |m, v| m.params.torque_balance.standstill_speed = v),
        V::real_parameter(116, "differentiator_bandwidth", "rad/s", FIXED, POSITIVE, "Bandwidth of the encoder differentiator giving speed and acceleration for Eq. (8)", |m| m.params.differentiator_bandwidth, |m, v| m.params.differentiator_bandwidth = v),
        V::real_parameter(120, "process_noise", "N2", TUNABLE, NON_NEGATIVE, "Q of Eq. (18)", |m| m.params.process_noise, |m, v| m.params.process_noise = v),
        V::real_parameter(121, "measurement_noise", "N2", TUNABLE, POSITIVE, "R of Eq. (17)", |m| m.params.measurement_noise, |m, v| m.params.measurement_noise = v),
        V::real_parameter(122, "initial_covariance", "N2", FIXED, NON_NEGATIVE, "P(0|0)", |m| m.params.initial_covariance, |m, v| m.params.initial_covariance = v),
        V::real_parameter(123, "sample_period", "s", FIXED, POSITIVE, "Period of one estimator update; each fmi2DoStep runs every update that falls into it", |m| m.params.sample_period, |m, v| m.params.sample_period = v),
        V::real_parameter(124, "angle_limit", "rad", FIXED, POSITIVE, "Largest plausible |motor_angle|; beyond it a sample is rejected", |m| m.params.angle_limit, |m, v| m.params.angle_limit = v),
        V::real_parameter(125, "current_limit", "A", FIXED, POSITIVE, "Largest plausible |motor_current_q|; beyond it a sample is rejected", |m| m.params.current_limit, |m, v| m.params.current_limit = v),
    ];

    fn initialize(&mut self, start_time: f64) -> Result<(), String> {
        self.params.validate()?;
        self.sensor = VirtualSensor::new(&self.params);
        self.start_time = start_time;
        self.samples = 0;
        Ok(())
    }

    /// Runs every sample `k` with `start_time + k*Ts` in `[time, time + step)` on the held
    /// inputs, so the samples do not depend on how the master chops time; a step shorter than
    /// `Ts` may run none and a longer one several (work bounded by `step/Ts + 1`).
    fn do_step(&mut self, time: f64, step: f64, log: &Logger) -> Status {
        let ts = self.params.sample_period;
        let end = time + step - 1e-6 * ts;
        let mut status = Status::Ok;
        while self.start_time + self.samples as f64 * ts < end {
            let e = *self
                .sensor
                .update(&self.params, self.motor_angle, self.motor_current_q);
            if e.status != SampleStatus::Ok {
                status = Status::Warning;
                let t = self.start_time + self.samples as f64 * ts;
                log.log(
                    Status::Warning,
                    format_args!(
                        "fmi2DoStep: sample {} at t = {t} s rejected ({:?}): motor_angle = {:e}, motor_current_q = {:e}; estimate held",
                        self.samples, e.status, self.motor_angle, self.motor_current_q
                    ),
                );
            }
            self.samples += 1;
        }
        status
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variable_table_is_consistent() {
        fmi2::table::validate::<EstimatorFmu>().unwrap();
    }
}
