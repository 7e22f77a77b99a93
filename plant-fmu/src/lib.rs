//! The plant as an FMU model: its variable table and its step. The C side is the shared glue
//! (`fmi2`); the cdylib in `fmus/plant` exports it as `EmbPlant`.

use fmi2::{
    Causality, DefaultExperiment, Kind, Logger, Model, ModelInfo, Status, Variability, Variable,
};
use serde::{Deserialize, Serialize};

use plant::{Inputs, Plant, PlantParams};

/// The equations section of `documentation/index.html`.
pub const EQUATIONS_HTML: &str = r#"<h2>Physics</h2>
<p>Equation numbers are those of the method's paper (Bae, Eum, Lee, EMB clamping-force estimation).
Integrated with a fixed internal step <code>dt</code> on the grid <code>t = k*dt</code>, independent of the
communication step; every noise source is seeded by <code>noise_seed</code>.</p>
<ul>
<li>q-axis electrics, Eq. (1) with i_d = 0: <code>L di/dt = v - R i - ke w</code>, <code>|v| &lt;= supply_voltage</code>; torque Eq. (3) <code>Tm = km i</code> plus cogging <code>A sin(n theta)</code>.</li>
<li>Motion, Eq. (5): <code>J dw/dt = Tm + Tcog - gamma F - Tf</code>, load torque Eq. (6) <code>Tl = gamma F</code>, pad travel <code>x = gamma theta</code>.</li>
<li>Friction, Eq. (7): Stribeck + Coulomb + viscous, plus load-dependent gear/screw friction <code>c F</code> with <code>c</code> larger while applying than while releasing; Karnopp stick/slip.</li>
<li>Caliper: air gap, then <code>F_e = k1 d + k3 d^3</code>; two Maxwell branches <code>dF_i/dt = g_i dF_e/dt - F_i/tau_i</code>; elasto-plastic hysteresis; <code>F = max(F_e + F_1 + F_2 + F_h, 0)</code>.</li>
<li>Control: cascaded PI force, speed and current loops with limits and anti-windup; clearance mode below <code>clearance_threshold</code>.</li>
<li>Sensors: encoder of <code>encoder_counts</code> per turn; current sensor with noise, offset and ADC quantisation; force sensor with noise.</li>
</ul>
<p>A NaN or infinite input is refused: the last finite value is held, <code>fmi2DoStep</code> returns fmi2Warning.</p>
"#;

/// Parameters, inputs and the plant state of one instance.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlantFmu {
    params: PlantParams,
    /// 0 = the plant's own force sensor closes the force loop, 1 = `force_feedback`.
    feedback_source: i32,
    force_demand: f64,
    force_feedback: f64,
    /// The last finite inputs, held over refused ones.
    held: Inputs,
    start_time: f64,
    plant: Plant,
}

impl Default for PlantFmu {
    fn default() -> Self {
        let params = PlantParams::default();
        PlantFmu {
            plant: Plant::new(params.clone()),
            params,
            feedback_source: 0,
            force_demand: 0.0,
            force_feedback: 0.0,
            held: Inputs::default(),
            start_time: 0.0,
        }
    }
}

const FIXED: Variability = Variability::Fixed;
const ANY: (Option<f64>, Option<f64>) = (None, None);
const POSITIVE: (Option<f64>, Option<f64>) = (Some(f64::MIN_POSITIVE), None);
const NON_NEGATIVE: (Option<f64>, Option<f64>) = (Some(0.0), None);

type V = Variable<PlantFmu>;

macro_rules! parameter {
    ($vr:expr, $name:literal, $unit:literal, $range:expr, $desc:literal, $($field:tt)+) => {
        V::real_parameter($vr, $name, $unit, FIXED, $range, $desc, |m| m.params.$($field)+, |m, v| m.params.$($field)+ = v)
    };
}

impl Model for PlantFmu {
    const INFO: ModelInfo = ModelInfo {
        model_name: "EmbPlant",
        model_identifier: "EmbPlant",
        description: "EMB virtual test bench: PMSM, planetary gear and ball screw, caliper with air gap, viscoelasticity and hysteresis, cascaded PI control, encoder, current and force sensors",
        version: env!("CARGO_PKG_VERSION"),
        state_version: 1,
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 32.0, step_size: 2e-4 },
    };

    #[rustfmt::skip]
    const VARIABLES: &'static [V] = &[
        V::real_input(0, "force_demand", "N", "Clamp-force demand", |m| m.force_demand, |m, v| m.force_demand = v),
        V::real_input(1, "force_feedback", "N", "External force feedback (e.g. an estimator), used when feedback_source = 1", |m| m.force_feedback, |m, v| m.force_feedback = v),
        V::real_output(10, "motor_angle", "rad", "Encoder angle, 1,000 counts per turn, zero at the released position", |m| m.plant.outputs().motor_angle),
        V::real_output(11, "motor_current_q", "A", "Measured q-axis current (noise, offset, ADC quantisation)", |m| m.plant.outputs().motor_current_q),
        V::real_output(12, "motor_speed", "rad/s", "Motor speed", |m| m.plant.outputs().motor_speed),
        V::real_output(13, "clamp_force", "N", "Exact clamp force", |m| m.plant.outputs().clamp_force),
        V::real_output(14, "clamp_force_sensor", "N", "Force-sensor reading", |m| m.plant.outputs().clamp_force_sensor),
        V::integer_parameter(100, "feedback_source", (0, 1), "0 = force loop on the plant's force sensor, 1 = on force_feedback", |m| m.feedback_source, |m, v| m.feedback_source = v),
        V::integer_parameter(101, "noise_seed", (0, i32::MAX), "Seed of every sensor-noise source", |m| m.params.noise_seed as i32, |m, v| m.params.noise_seed = v as u64),
        V::integer_parameter(102, "encoder_counts", (1, i32::MAX), "Encoder counts per motor turn (bench)", |m| m.params.encoder_counts as i32, |m, v| m.params.encoder_counts = v as u32),
        V::integer_parameter(103, "current_adc_bits", (1, 24), "Current ADC resolution [bit]", |m| m.params.current_adc_bits as i32, |m, v| m.params.current_adc_bits = v as u32),
        parameter!(110, "dt", "s", (Some(1e-7), Some(1e-4)), "Internal integration step", dt),
        parameter!(111, "km", "N.m/A", POSITIVE, "Motor torque constant, Eq. (3) (published EMB models)", km),
        parameter!(112, "ke", "V.s/rad", NON_NEGATIVE, "Back-EMF constant, Eq. (1)", ke),
        parameter!(113, "resistance", "Ohm", POSITIVE, "Winding resistance R, Eq. (1)", resistance),
        parameter!(114, "inductance", "H", POSITIVE, "q-axis inductance L, Eq. (1)", inductance),
        parameter!(115, "supply_voltage", "V", POSITIVE, "Supply voltage limit on |v_q|", supply_voltage),
        parameter!(116, "cogging_amplitude", "N.m", NON_NEGATIVE, "Cogging torque amplitude", cogging_amplitude),
        parameter!(117, "cogging_periods", "", NON_NEGATIVE, "Cogging periods per turn [1]", cogging_periods),
        parameter!(118, "inertia", "kg.m2", POSITIVE, "Lumped inertia J on the motor side, Eq. (5) (published EMB models)", inertia),
        parameter!(119, "gamma", "m", POSITIVE, "Gear-train gain, Eq. (6) (published EMB models)", gamma),
        parameter!(120, "coulomb_torque", "N.m", NON_NEGATIVE, "Coulomb friction T_c, Eq. (7) (published EMB models)", coulomb_torque),
        parameter!(121, "stiction_torque", "N.m", NON_NEGATIVE, "Stiction friction T_s, Eq. (7) (published EMB models)", stiction_torque),
        parameter!(122, "stribeck_speed", "rad/s", POSITIVE, "Stribeck speed, Eq. (7)", stribeck_speed),
        parameter!(123, "viscous_coeff", "N.m.s/rad", NON_NEGATIVE, "Viscous friction B_v, Eq. (7) (published EMB models)", viscous_coeff),
        parameter!(124, "load_friction_apply", "m", NON_NEGATIVE, "Load-dependent friction while applying [N.m/N] (published EMB models)", load_friction_apply),
        parameter!(125, "load_friction_release", "m", NON_NEGATIVE, "Load-dependent friction while releasing [N.m/N]", load_friction_release),
        parameter!(126, "stick_speed_band", "rad/s", POSITIVE, "Karnopp stick band", stick_speed_band),
        parameter!(127, "friction_scale", "", NON_NEGATIVE, "Multiplies every friction term (robustness knob) [1]", friction_scale),
        parameter!(130, "air_gap", "m", NON_NEGATIVE, "Pad clearance (robustness knob)", air_gap),
        parameter!(131, "k1", "N/m", NON_NEGATIVE, "Linear caliper stiffness", k1),
        parameter!(132, "k3", "N/m3", NON_NEGATIVE, "Cubic caliper stiffness", k3),
        parameter!(133, "stiffness_scale", "", POSITIVE, "Multiplies the caliper stiffness (robustness knob) [1]", stiffness_scale),
        parameter!(134, "maxwell_gain_1", "", NON_NEGATIVE, "Gain of the fast viscoelastic branch [1]", maxwell_gain[0]),
        parameter!(135, "maxwell_gain_2", "", NON_NEGATIVE, "Gain of the slow viscoelastic branch [1]", maxwell_gain[1]),
        parameter!(136, "maxwell_tau_1", "s", POSITIVE, "Time constant of the fast viscoelastic branch", maxwell_tau[0]),
        parameter!(137, "maxwell_tau_2", "s", POSITIVE, "Time constant of the slow viscoelastic branch", maxwell_tau[1]),
        parameter!(138, "hysteresis_fraction", "", NON_NEGATIVE, "Hysteresis force bound as a fraction of F_e [1]", hysteresis_fraction),
        parameter!(139, "hysteresis_stiffness", "N/m", POSITIVE, "Stiffness of the hysteresis element before it slips", hysteresis_stiffness),
        parameter!(140, "current_noise_std", "A", NON_NEGATIVE, "Current-sensor noise standard deviation (robustness knob)", current_noise_std),
        parameter!(141, "current_offset", "A", ANY, "Current-sensor offset (robustness knob)", current_offset),
        parameter!(142, "current_adc_range", "A", POSITIVE, "Current ADC full scale, symmetric", current_adc_range),
        parameter!(143, "force_noise_std", "N", NON_NEGATIVE, "Force-sensor noise standard deviation", force_noise_std),
        parameter!(150, "force_kp", "(rad/s)/N", NON_NEGATIVE, "Force PI proportional gain", force_kp),
        parameter!(151, "force_ki", "(rad/s)/(N.s)", NON_NEGATIVE, "Force PI integral gain", force_ki),
        parameter!(152, "force_gain_reference", "N", POSITIVE, "Force at which the scheduled force gains equal force_kp, force_ki", force_gain_reference),
        parameter!(153, "force_integration_band", "N", NON_NEGATIVE, "Force error below which the force integrator integrates", force_integration_band),
        parameter!(154, "speed_limit", "rad/s", POSITIVE, "Speed-command limit", speed_limit),
        parameter!(155, "speed_kp", "A/(rad/s)", NON_NEGATIVE, "Speed PI proportional gain", speed_kp),
        parameter!(156, "speed_ki", "A/rad", NON_NEGATIVE, "Speed PI integral gain", speed_ki),
        parameter!(157, "current_limit", "A", POSITIVE, "q-current command limit", current_limit),
        parameter!(158, "current_bandwidth", "rad/s", POSITIVE, "Current-loop bandwidth", current_bandwidth),
        parameter!(159, "clearance_threshold", "N", NON_NEGATIVE, "Demand below which the controller releases to the rest position", clearance_threshold),
        parameter!(160, "position_kp", "1/s", NON_NEGATIVE, "Clearance-mode position gain", position_kp),
        parameter!(161, "release_speed_limit", "rad/s", POSITIVE, "Clearance-mode speed limit", release_speed_limit),
        parameter!(162, "approach_speed", "rad/s", NON_NEGATIVE, "Minimum closing speed before contact", approach_speed),
        parameter!(163, "approach_force", "N", NON_NEGATIVE, "Fed-back force below which the pads count as not in contact", approach_force),
    ];

    fn initialize(&mut self, start_time: f64) -> Result<(), String> {
        self.plant = Plant::new(self.params.clone());
        self.start_time = start_time;
        Ok(())
    }

    /// Advances the plant over the step with the inputs held; a NaN or infinite input is
    /// refused and its last finite value held.
    fn do_step(&mut self, time: f64, step: f64, log: &Logger) -> Status {
        let mut status = Status::Ok;
        for (name, value, held) in [
            (
                "force_demand",
                self.force_demand,
                &mut self.held.force_demand,
            ),
            (
                "force_feedback",
                self.force_feedback,
                &mut self.held.force_feedback,
            ),
        ] {
            if value.is_finite() {
                *held = value;
            } else {
                status = Status::Warning;
                log.log(
                    Status::Warning,
                    format_args!(
                        "fmi2DoStep: {name} = {value} at t = {time} s refused; holding {held}"
                    ),
                );
            }
        }
        self.held.use_external_feedback = self.feedback_source == 1;
        self.plant
            .advance(time + step - self.start_time, &self.held);
        status
    }
}

/// The plant parameters after `name=value` assignments (the `--set-plant` option of the bench
/// tools), each checked against [`PlantFmu`]'s variable table as `fmi2SetReal`/`fmi2SetInteger`
/// would check it (name, type, bounds). `feedback_source` is refused: the native bench closes
/// the force loop on the plant's force sensor.
///
/// # Errors
/// A message naming the assignment.
pub fn plant_params(assignments: &[impl AsRef<str>]) -> Result<PlantParams, String> {
    let mut model = PlantFmu::default();
    for item in assignments {
        let item = item.as_ref();
        let bad = |why: &str| format!("--set-plant {item}: {why}");
        let (name, value) = item
            .split_once('=')
            .ok_or_else(|| bad("expected NAME=VALUE"))?;
        let (name, value) = (name.trim(), value.trim());
        if name == "feedback_source" {
            return Err(bad(
                "the native bench closes the force loop on the plant's force sensor",
            ));
        }
        let variable = PlantFmu::VARIABLES
            .iter()
            .find(|v| v.name == name && v.causality == Causality::Parameter)
            .ok_or_else(|| bad(&format!("EmbPlant has no parameter '{name}'")))?;
        let range = |min: Option<String>, max: Option<String>| {
            let (min, max) = (min.unwrap_or("-inf".into()), max.unwrap_or("inf".into()));
            bad(&format!("outside the parameter's range [{min}, {max}]"))
        };
        match variable.kind {
            Kind::Real {
                min,
                max,
                set: Some(set),
                ..
            } => {
                let v: f64 = value.parse().map_err(|_| bad("not a number"))?;
                if !v.is_finite() || min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                    return Err(range(
                        min.map(|m| m.to_string()),
                        max.map(|m| m.to_string()),
                    ));
                }
                set(&mut model, v);
            }
            Kind::Integer {
                min,
                max,
                set: Some(set),
                ..
            } => {
                let v: i32 = value.parse().map_err(|_| bad("not an integer"))?;
                if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                    return Err(range(
                        min.map(|m| m.to_string()),
                        max.map(|m| m.to_string()),
                    ));
                }
                set(&mut model, v);
            }
            _ => return Err(bad("not a settable Real or Integer parameter")),
        }
    }
    Ok(model.params)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variable_table_is_consistent() {
        fmi2::table::validate::<PlantFmu>().unwrap();
    }

    #[test]
    fn plant_params_sets_through_the_variable_table_and_names_bad_assignments() {
        let p = plant_params(&["friction_scale = 0.25", "noise_seed=7"]).unwrap();
        assert_eq!((p.friction_scale, p.noise_seed), (0.25, 7));
        assert_eq!(plant_params(&[""; 0]).unwrap(), PlantParams::default());
        for (item, why) in [
            ("friction_scale", "expected NAME=VALUE"),
            ("no_such=1", "EmbPlant has no parameter 'no_such'"),
            ("feedback_source=1", "closes the force loop"),
            (
                "friction_scale=-1",
                "outside the parameter's range [0, inf]",
            ),
            ("noise_seed=0.5", "not an integer"),
            ("motor_angle=1", "no parameter 'motor_angle'"),
        ] {
            let err = plant_params(&[item]).unwrap_err();
            assert!(
                err.starts_with(&format!("--set-plant {item}: ")) && err.contains(why),
                "{err}"
            );
        }
    }
}
