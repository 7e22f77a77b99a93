//! An independent Rust importer, the `fmi` crate, loads the packaged FMUs and co-simulates the
//! `stepwise` profile: its results equal the native bench loop (the libraries linked directly)
//! bit for bit. Without packaged FMUs (a fresh clone) the test says to run `./build-fmu` and
//! passes without checking anything.

use std::path::{Path, PathBuf};

use calibration::recording::Column;
use calibration::virtual_bench;
use emb_force::estimator::EstimatorParams;
use estimator_fmu::EstimatorFmu;
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common};
use fmi::traits::FmiImport;
use fmi::traits::FmiInstance;
use plant::{PlantParams, Profile};

/// The packaged FMU, or `None` after telling on stderr how to build it.
fn fmu(name: &str) -> Option<PathBuf> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/fmu")
        .join(format!("{name}.fmu"));
    if !path.exists() {
        eprintln!(
            "fmi_importer: skipped, {} is missing: run ./build-fmu first",
            path.display()
        );
        return None;
    }
    Some(path)
}

/// The parameters an FMU starts with: those its binary reads from `resources/parameters.json`,
/// which `fmu_package::check_fmu` also checks against the XML start values, so the native run
/// uses exactly what the packaged binary reads.
fn start_parameters(path: &Path) -> EstimatorParams {
    *fmu_package::check_fmu::<EstimatorFmu>(path)
        .unwrap_or_else(|e| panic!("{e}"))
        .start
        .params()
}

/// The value reference of `name` in the packaged XML, which must be the one the code declares.
fn vr(import: &Fmi2Import, name: &str, declared: u32) -> u32 {
    let md = import.model_description();
    let packaged = md
        .model_variables
        .variables
        .iter()
        .find(|v| v.name == name)
        .unwrap_or_else(|| panic!("{name}"))
        .value_reference;
    assert_eq!(packaged, declared, "{name}: stale FMU? run ./build-fmu");
    declared
}

#[test]
fn fmi_crate_cosimulation_equals_the_native_bench() {
    let (Some(plant_path), Some(estimator_path)) = (fmu("EmbPlant"), fmu("EmbForceEstimator"))
    else {
        return;
    };
    let params = start_parameters(&estimator_path);
    let native = virtual_bench::record(Profile::Stepwise, &PlantParams::default(), &params);

    let plant_import: Fmi2Import = fmi::import::from_path(&plant_path).unwrap();
    let est_import: Fmi2Import = fmi::import::from_path(&estimator_path).unwrap();
    let mut plant = plant_import.instantiate_cs("plant", false, false).unwrap();
    let mut est = est_import
        .instantiate_cs("estimator", false, false)
        .unwrap();
    for inst in [&mut plant as &mut dyn Init, &mut est] {
        inst.init();
    }
    let demand = vr(&plant_import, "force_demand", plant_fmu::vr::FORCE_DEMAND);
    // The sensor outputs and the exact force; the drift outputs that follow are not recorded.
    let plant_out: [u32; 5] = std::array::from_fn(|i| {
        let (name, declared) = plant_fmu::OUTPUTS[i];
        vr(&plant_import, name, declared)
    });
    use estimator_fmu::vr as e;
    let est_in = [
        ("motor_angle", e::MOTOR_ANGLE),
        ("motor_current_q", e::MOTOR_CURRENT_Q),
    ]
    .map(|(name, declared)| vr(&est_import, name, declared));
    let est_out = [
        ("clamp_force", e::CLAMP_FORCE),
        ("clamp_force_stiffness", e::CLAMP_FORCE_STIFFNESS),
        ("clamp_force_torque", e::CLAMP_FORCE_TORQUE),
    ]
    .map(|(name, declared)| vr(&est_import, name, declared));

    let columns = [
        Column::MotorAngle,
        Column::MotorCurrentQ,
        Column::MotorSpeed,
        Column::ClampForce,
        Column::ClampForceSensor,
        Column::ClampForceEstimate,
        Column::ClampForceStiffness,
        Column::ClampForceTorque,
    ]
    .map(|c| native.column(c).unwrap());
    let h = plant::profiles::SAMPLE_INTERVAL;
    let (mut p, mut e) = ([0.0; 5], [0.0; 3]);
    #[allow(clippy::needless_range_loop)]
    // k is the sample index of the time grid and of every column
    for k in 0..native.len() {
        let t = k as f64 * h;
        plant
            .set_real(&[demand], &[Profile::Stepwise.demand(t)])
            .unwrap();
        plant.get_real(&plant_out, &mut p).unwrap();
        est.set_real(&est_in, &p[..2]).unwrap();
        est.do_step(t, h, true).unwrap();
        est.get_real(&est_out, &mut e).unwrap();
        for (i, got) in p.iter().chain(e.iter()).enumerate() {
            assert_eq!(
                f64::to_bits(*got),
                columns[i][k].to_bits(),
                "sample {k}, column {i}: {got} vs {}",
                columns[i][k]
            );
        }
        plant.do_step(t, h, true).unwrap();
    }
}

trait Init {
    fn init(&mut self);
}

impl Init for fmi::fmi2::instance::InstanceCS {
    fn init(&mut self) {
        FmiInstance::enter_initialization_mode(self, None, 0.0, None).unwrap();
        FmiInstance::exit_initialization_mode(self).unwrap();
    }
}
