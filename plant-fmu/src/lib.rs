//! The plant as an FMU model: its variable table and its step. The C side is the shared glue
//! (`fmi2`); the cdylib in `fmus/plant` exports it as `EmbPlant`.

use fmi2::{
    bounds, Causality, DefaultExperiment, InitError, Kind, Logger, Model, ModelInfo, Status,
    Variable,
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

/// The value references of the variables: inputs 0-1, outputs 10-14, parameters from 100.
pub mod vr {
    pub const FORCE_DEMAND: u32 = 0;
    pub const FORCE_FEEDBACK: u32 = 1;
    pub const MOTOR_ANGLE: u32 = 10;
    pub const MOTOR_CURRENT_Q: u32 = 11;
    pub const MOTOR_SPEED: u32 = 12;
    pub const CLAMP_FORCE: u32 = 13;
    pub const CLAMP_FORCE_SENSOR: u32 = 14;
    pub const FEEDBACK_SOURCE: u32 = 100;
    pub const NOISE_SEED: u32 = 101;
    pub const ENCODER_COUNTS: u32 = 102;
    pub const CURRENT_ADC_BITS: u32 = 103;
    pub const DT: u32 = 110;
    pub const KM: u32 = 111;
    pub const KE: u32 = 112;
    pub const RESISTANCE: u32 = 113;
    pub const INDUCTANCE: u32 = 114;
    pub const SUPPLY_VOLTAGE: u32 = 115;
    pub const COGGING_AMPLITUDE: u32 = 116;
    pub const COGGING_PERIODS: u32 = 117;
    pub const INERTIA: u32 = 118;
    pub const GAMMA: u32 = 119;
    pub const COULOMB_TORQUE: u32 = 120;
    pub const STICTION_TORQUE: u32 = 121;
    pub const STRIBECK_SPEED: u32 = 122;
    pub const VISCOUS_COEFF: u32 = 123;
    pub const LOAD_FRICTION_APPLY: u32 = 124;
    pub const LOAD_FRICTION_RELEASE: u32 = 125;
    pub const STICK_SPEED_BAND: u32 = 126;
    pub const FRICTION_SCALE: u32 = 127;
    pub const AIR_GAP: u32 = 130;
    pub const K1: u32 = 131;
    pub const K3: u32 = 132;
    pub const STIFFNESS_SCALE: u32 = 133;
    pub const MAXWELL_GAIN_1: u32 = 134;
    pub const MAXWELL_GAIN_2: u32 = 135;
    pub const MAXWELL_TAU_1: u32 = 136;
    pub const MAXWELL_TAU_2: u32 = 137;
    pub const HYSTERESIS_FRACTION: u32 = 138;
    pub const HYSTERESIS_STIFFNESS: u32 = 139;
    pub const CURRENT_NOISE_STD: u32 = 140;
    pub const CURRENT_OFFSET: u32 = 141;
    pub const CURRENT_ADC_RANGE: u32 = 142;
    pub const FORCE_NOISE_STD: u32 = 143;
    pub const FORCE_KP: u32 = 150;
    pub const FORCE_KI: u32 = 151;
    pub const FORCE_GAIN_REFERENCE: u32 = 152;
    pub const FORCE_INTEGRATION_BAND: u32 = 153;
    pub const SPEED_LIMIT: u32 = 154;
    pub const SPEED_KP: u32 = 155;
    pub const SPEED_KI: u32 = 156;
    pub const CURRENT_LIMIT: u32 = 157;
    pub const CURRENT_BANDWIDTH: u32 = 158;
    pub const CLEARANCE_THRESHOLD: u32 = 159;
    pub const POSITION_KP: u32 = 160;
    pub const RELEASE_SPEED_LIMIT: u32 = 161;
    pub const APPROACH_SPEED: u32 = 162;
    pub const APPROACH_FORCE: u32 = 163;
}

/// The outputs in table order.
pub const OUTPUTS: [(&str, u32); 5] = fmi2::table::outputs::<PlantFmu, 5>();

impl Model for PlantFmu {
    const INFO: ModelInfo = ModelInfo {
        model_name: "EmbPlant",
        model_identifier: "EmbPlant",
        description: "EMB virtual test bench: PMSM, planetary gear and ball screw, caliper with air gap, viscoelasticity and hysteresis, cascaded PI control, encoder, current and force sensors",
        version: env!("CARGO_PKG_VERSION"),
        state_version: 1,
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 32.0, step_size: 2e-4 },
    };

    const VARIABLES: &'static [Variable<Self>] = &[
        fmi2::real_input! {
            vr: vr::FORCE_DEMAND,
            name: "force_demand",
            unit: "N",
            description: "Clamp-force demand",
            field: force_demand,
        },
        fmi2::real_input! {
            vr: vr::FORCE_FEEDBACK,
            name: "force_feedback",
            unit: "N",
            description: "External force feedback (e.g. an estimator), used when feedback_source = 1",
            field: force_feedback,
        },
        fmi2::real_output! {
            vr: vr::MOTOR_ANGLE,
            name: "motor_angle",
            unit: "rad",
            description: "Encoder angle, 1,000 counts per turn, zero at the released position",
            get: |m| m.plant.outputs().motor_angle,
        },
        fmi2::real_output! {
            vr: vr::MOTOR_CURRENT_Q,
            name: "motor_current_q",
            unit: "A",
            description: "Measured q-axis current (noise, offset, ADC quantisation)",
            get: |m| m.plant.outputs().motor_current_q,
        },
        fmi2::real_output! {
            vr: vr::MOTOR_SPEED,
            name: "motor_speed",
            unit: "rad/s",
            description: "Motor speed",
            get: |m| m.plant.outputs().motor_speed,
        },
        fmi2::real_output! {
            vr: vr::CLAMP_FORCE,
            name: "clamp_force",
            unit: "N",
            description: "Exact clamp force",
            get: |m| m.plant.outputs().clamp_force,
        },
        fmi2::real_output! {
            vr: vr::CLAMP_FORCE_SENSOR,
            name: "clamp_force_sensor",
            unit: "N",
            description: "Force-sensor reading",
            get: |m| m.plant.outputs().clamp_force_sensor,
        },
        fmi2::integer_parameter! {
            vr: vr::FEEDBACK_SOURCE,
            name: "feedback_source",
            variability: Fixed,
            min: 0,
            max: 1,
            description: "0 = force loop on the plant's force sensor, 1 = on force_feedback",
            field: feedback_source,
        },
        fmi2::integer_parameter! {
            vr: vr::NOISE_SEED,
            name: "noise_seed",
            variability: Fixed,
            min: 0,
            max: i32::MAX,
            description: "Seed of every sensor-noise source",
            field: params.noise_seed,
        },
        fmi2::integer_parameter! {
            vr: vr::ENCODER_COUNTS,
            name: "encoder_counts",
            variability: Fixed,
            min: 1,
            max: i32::MAX,
            description: "Encoder counts per motor turn (bench)",
            field: params.encoder_counts,
        },
        fmi2::integer_parameter! {
            vr: vr::CURRENT_ADC_BITS,
            name: "current_adc_bits",
            variability: Fixed,
            min: 1,
            max: 24,
            description: "Current ADC resolution [bit]",
            field: params.current_adc_bits,
        },
        fmi2::real_parameter! {
            vr: vr::DT,
            name: "dt",
            unit: "s",
            variability: Fixed,
            bounds: bounds::between(1e-7, 1e-4),
            description: "Internal integration step",
            field: params.dt,
        },
        fmi2::real_parameter! {
            vr: vr::KM,
            name: "km",
            unit: "N.m/A",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Motor torque constant, Eq. (3) (published EMB models)",
            field: params.km,
        },
        fmi2::real_parameter! {
            vr: vr::KE,
            name: "ke",
            unit: "V.s/rad",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Back-EMF constant, Eq. (1)",
            field: params.ke,
        },
        fmi2::real_parameter! {
            vr: vr::RESISTANCE,
            name: "resistance",
            unit: "Ohm",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Winding resistance R, Eq. (1)",
            field: params.resistance,
        },
        fmi2::real_parameter! {
            vr: vr::INDUCTANCE,
            name: "inductance",
            unit: "H",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "q-axis inductance L, Eq. (1)",
            field: params.inductance,
        },
        fmi2::real_parameter! {
            vr: vr::SUPPLY_VOLTAGE,
            name: "supply_voltage",
            unit: "V",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Supply voltage limit on |v_q|",
            field: params.supply_voltage,
        },
        fmi2::real_parameter! {
            vr: vr::COGGING_AMPLITUDE,
            name: "cogging_amplitude",
            unit: "N.m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Cogging torque amplitude",
            field: params.cogging_amplitude,
        },
        fmi2::real_parameter! {
            vr: vr::COGGING_PERIODS,
            name: "cogging_periods",
            unit: "",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Cogging periods per turn [1]",
            field: params.cogging_periods,
        },
        fmi2::real_parameter! {
            vr: vr::INERTIA,
            name: "inertia",
            unit: "kg.m2",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Lumped inertia J on the motor side, Eq. (5) (published EMB models)",
            field: params.inertia,
        },
        fmi2::real_parameter! {
            vr: vr::GAMMA,
            name: "gamma",
            unit: "m",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Gear-train gain, Eq. (6) (published EMB models)",
            field: params.gamma,
        },
        fmi2::real_parameter! {
            vr: vr::COULOMB_TORQUE,
            name: "coulomb_torque",
            unit: "N.m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Coulomb friction T_c, Eq. (7) (published EMB models)",
            field: params.coulomb_torque,
        },
        fmi2::real_parameter! {
            vr: vr::STICTION_TORQUE,
            name: "stiction_torque",
            unit: "N.m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Stiction friction T_s, Eq. (7) (published EMB models)",
            field: params.stiction_torque,
        },
        fmi2::real_parameter! {
            vr: vr::STRIBECK_SPEED,
            name: "stribeck_speed",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Stribeck speed, Eq. (7)",
            field: params.stribeck_speed,
        },
        fmi2::real_parameter! {
            vr: vr::VISCOUS_COEFF,
            name: "viscous_coeff",
            unit: "N.m.s/rad",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Viscous friction B_v, Eq. (7) (published EMB models)",
            field: params.viscous_coeff,
        },
        fmi2::real_parameter! {
            vr: vr::LOAD_FRICTION_APPLY,
            name: "load_friction_apply",
            unit: "m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Load-dependent friction while applying [N.m/N] (published EMB models)",
            field: params.load_friction_apply,
        },
        fmi2::real_parameter! {
            vr: vr::LOAD_FRICTION_RELEASE,
            name: "load_friction_release",
            unit: "m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Load-dependent friction while releasing [N.m/N]",
            field: params.load_friction_release,
        },
        fmi2::real_parameter! {
            vr: vr::STICK_SPEED_BAND,
            name: "stick_speed_band",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Karnopp stick band",
            field: params.stick_speed_band,
        },
        fmi2::real_parameter! {
            vr: vr::FRICTION_SCALE,
            name: "friction_scale",
            unit: "",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Multiplies every friction term (robustness knob) [1]",
            field: params.friction_scale,
        },
        fmi2::real_parameter! {
            vr: vr::AIR_GAP,
            name: "air_gap",
            unit: "m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Pad clearance (robustness knob)",
            field: params.air_gap,
        },
        fmi2::real_parameter! {
            vr: vr::K1,
            name: "k1",
            unit: "N/m",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Linear caliper stiffness",
            field: params.k1,
        },
        fmi2::real_parameter! {
            vr: vr::K3,
            name: "k3",
            unit: "N/m3",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Cubic caliper stiffness",
            field: params.k3,
        },
        fmi2::real_parameter! {
            vr: vr::STIFFNESS_SCALE,
            name: "stiffness_scale",
            unit: "",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Multiplies the caliper stiffness (robustness knob) [1]",
            field: params.stiffness_scale,
        },
        fmi2::real_parameter! {
            vr: vr::MAXWELL_GAIN_1,
            name: "maxwell_gain_1",
            unit: "",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Gain of the fast viscoelastic branch [1]",
            field: params.maxwell_gain[0],
        },
        fmi2::real_parameter! {
            vr: vr::MAXWELL_GAIN_2,
            name: "maxwell_gain_2",
            unit: "",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Gain of the slow viscoelastic branch [1]",
            field: params.maxwell_gain[1],
        },
        fmi2::real_parameter! {
            vr: vr::MAXWELL_TAU_1,
            name: "maxwell_tau_1",
            unit: "s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Time constant of the fast viscoelastic branch",
            field: params.maxwell_tau[0],
        },
        fmi2::real_parameter! {
            vr: vr::MAXWELL_TAU_2,
            name: "maxwell_tau_2",
            unit: "s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Time constant of the slow viscoelastic branch",
            field: params.maxwell_tau[1],
        },
        fmi2::real_parameter! {
            vr: vr::HYSTERESIS_FRACTION,
            name: "hysteresis_fraction",
            unit: "",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Hysteresis force bound as a fraction of F_e [1]",
            field: params.hysteresis_fraction,
        },
        fmi2::real_parameter! {
            vr: vr::HYSTERESIS_STIFFNESS,
            name: "hysteresis_stiffness",
            unit: "N/m",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Stiffness of the hysteresis element before it slips",
            field: params.hysteresis_stiffness,
        },
        fmi2::real_parameter! {
            vr: vr::CURRENT_NOISE_STD,
            name: "current_noise_std",
            unit: "A",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Current-sensor noise standard deviation (robustness knob)",
            field: params.current_noise_std,
        },
        fmi2::real_parameter! {
            vr: vr::CURRENT_OFFSET,
            name: "current_offset",
            unit: "A",
            variability: Fixed,
            bounds: bounds::ANY,
            description: "Current-sensor offset (robustness knob)",
            field: params.current_offset,
        },
        fmi2::real_parameter! {
            vr: vr::CURRENT_ADC_RANGE,
            name: "current_adc_range",
            unit: "A",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Current ADC full scale, symmetric",
            field: params.current_adc_range,
        },
        fmi2::real_parameter! {
            vr: vr::FORCE_NOISE_STD,
            name: "force_noise_std",
            unit: "N",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Force-sensor noise standard deviation",
            field: params.force_noise_std,
        },
        fmi2::real_parameter! {
            vr: vr::FORCE_KP,
            name: "force_kp",
            unit: "(rad/s)/N",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Force PI proportional gain",
            field: params.force_kp,
        },
        fmi2::real_parameter! {
            vr: vr::FORCE_KI,
            name: "force_ki",
            unit: "(rad/s)/(N.s)",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Force PI integral gain",
            field: params.force_ki,
        },
        fmi2::real_parameter! {
            vr: vr::FORCE_GAIN_REFERENCE,
            name: "force_gain_reference",
            unit: "N",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Force at which the scheduled force gains equal force_kp, force_ki",
            field: params.force_gain_reference,
        },
        fmi2::real_parameter! {
            vr: vr::FORCE_INTEGRATION_BAND,
            name: "force_integration_band",
            unit: "N",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Force error below which the force integrator integrates",
            field: params.force_integration_band,
        },
        fmi2::real_parameter! {
            vr: vr::SPEED_LIMIT,
            name: "speed_limit",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Speed-command limit",
            field: params.speed_limit,
        },
        fmi2::real_parameter! {
            vr: vr::SPEED_KP,
            name: "speed_kp",
            unit: "A/(rad/s)",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Speed PI proportional gain",
            field: params.speed_kp,
        },
        fmi2::real_parameter! {
            vr: vr::SPEED_KI,
            name: "speed_ki",
            unit: "A/rad",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Speed PI integral gain",
            field: params.speed_ki,
        },
        fmi2::real_parameter! {
            vr: vr::CURRENT_LIMIT,
            name: "current_limit",
            unit: "A",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "q-current command limit",
            field: params.current_limit,
        },
        fmi2::real_parameter! {
            vr: vr::CURRENT_BANDWIDTH,
            name: "current_bandwidth",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Current-loop bandwidth",
            field: params.current_bandwidth,
        },
        fmi2::real_parameter! {
            vr: vr::CLEARANCE_THRESHOLD,
            name: "clearance_threshold",
            unit: "N",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Demand below which the controller releases to the rest position",
            field: params.clearance_threshold,
        },
        fmi2::real_parameter! {
            vr: vr::POSITION_KP,
            name: "position_kp",
            unit: "1/s",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Clearance-mode position gain",
            field: params.position_kp,
        },
        fmi2::real_parameter! {
            vr: vr::RELEASE_SPEED_LIMIT,
            name: "release_speed_limit",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::POSITIVE,
            description: "Clearance-mode speed limit",
            field: params.release_speed_limit,
        },
        fmi2::real_parameter! {
            vr: vr::APPROACH_SPEED,
            name: "approach_speed",
            unit: "rad/s",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Minimum closing speed before contact",
            field: params.approach_speed,
        },
        fmi2::real_parameter! {
            vr: vr::APPROACH_FORCE,
            name: "approach_force",
            unit: "N",
            variability: Fixed,
            bounds: bounds::NON_NEGATIVE,
            description: "Fed-back force below which the pads count as not in contact",
            field: params.approach_force,
        },
    ];

    fn initialize(&mut self, start_time: f64) -> Result<(), InitError> {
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

/// A `--set-plant NAME=VALUE` assignment that [`plant_params`] refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--set-plant {assignment}: {reason}")]
pub struct AssignmentError {
    pub assignment: String,
    pub reason: Refusal,
}

/// Why an assignment was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("expected NAME=VALUE")]
    Syntax,
    #[error("the native bench closes the force loop on the plant's force sensor")]
    FeedbackSource,
    #[error("EmbPlant has no parameter '{0}'")]
    Unknown(String),
    #[error("not a number")]
    NotANumber(#[source] std::num::ParseFloatError),
    #[error("not an integer")]
    NotAnInteger(#[source] std::num::ParseIntError),
    #[error("outside the parameter's range [{min}, {max}]")]
    Range { min: String, max: String },
    #[error("not a settable Real or Integer parameter")]
    NotSettable,
}

/// The plant parameters after `name=value` assignments (the `--set-plant` option of the bench
/// tools), each checked against [`PlantFmu`]'s variable table as `fmi2SetReal`/`fmi2SetInteger`
/// would check it (name, type, bounds). `feedback_source` is refused: the native bench closes
/// the force loop on the plant's force sensor.
///
/// # Errors
/// The first refused assignment and why.
pub fn plant_params(assignments: &[impl AsRef<str>]) -> Result<PlantParams, AssignmentError> {
    let mut model = PlantFmu::default();
    for item in assignments {
        let item = item.as_ref();
        let bad = |reason: Refusal| AssignmentError {
            assignment: item.into(),
            reason,
        };
        let (name, value) = item.split_once('=').ok_or_else(|| bad(Refusal::Syntax))?;
        let (name, value) = (name.trim(), value.trim());
        if name == "feedback_source" {
            return Err(bad(Refusal::FeedbackSource));
        }
        let variable = PlantFmu::VARIABLES
            .iter()
            .find(|v| v.name == name && v.causality == Causality::Parameter)
            .ok_or_else(|| bad(Refusal::Unknown(name.into())))?;
        let range = |min: Option<String>, max: Option<String>| {
            bad(Refusal::Range {
                min: min.unwrap_or("-inf".into()),
                max: max.unwrap_or("inf".into()),
            })
        };
        match variable.kind {
            Kind::Real {
                min,
                max,
                set: Some(set),
                ..
            } => {
                let v: f64 = value.parse().map_err(|e| bad(Refusal::NotANumber(e)))?;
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
                let v: i32 = value.parse().map_err(|e| bad(Refusal::NotAnInteger(e)))?;
                if min.is_some_and(|m| v < m) || max.is_some_and(|m| v > m) {
                    return Err(range(
                        min.map(|m| m.to_string()),
                        max.map(|m| m.to_string()),
                    ));
                }
                set(&mut model, v);
            }
            _ => return Err(bad(Refusal::NotSettable)),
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
        assert_eq!(OUTPUTS.map(|(_, vr)| vr), [10, 11, 12, 13, 14]);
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
            let err = plant_params(&[item]).unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("--set-plant {item}: ")) && err.contains(why),
                "{err}"
            );
        }
    }
}
