//! An independent Rust importer, the `fmi` crate, loads the packaged FMUs (run `./build-fmu`
//! first) and co-simulates the `stepwise` profile: its results equal the native bench loop
//! (the libraries linked directly) bit for bit.

use std::io::Read;
use std::path::{Path, PathBuf};

use calibration::virtual_bench;
use emb_force::estimator::EstimatorParams;
use estimator_fmu::EstimatorFmu;
use calibration::recording::Column;
use plant::{PlantParams, Profile};
use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common};
use fmi::traits::FmiImport;
use fmi::traits::FmiInstance;
use fmi2::{Kind, Model};

fn fmu(name: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target/fmu")
        .join(format!("{name}.fmu"));
    assert!(
        path.exists(),
        "{} is missing: run ./build-fmu first",
        path.display()
    );
    path
}

/// The parameters an FMU starts with: its XML start values applied through the variable
/// table, so the native run uses exactly what the packaged binary was built with.
fn start_parameters(path: &Path) -> EstimatorParams {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path).unwrap()).unwrap();
    let mut xml = String::new();
    zip.by_name("modelDescription.xml")
        .unwrap()
        .read_to_string(&mut xml)
        .unwrap();
    let md = model_description::parse(&xml).unwrap();
    let mut model = EstimatorFmu::default();
    for sv in md
        .model_variables
        .variables
        .iter()
        .filter(|v| v.causality == "parameter")
    {
        let var = EstimatorFmu::VARIABLES
            .iter()
            .find(|v| v.name == sv.name)
            .expect("known parameter");
        if let (Kind::Real { set: Some(set), .. }, Some(r)) = (&var.kind, &sv.real) {
            set(&mut model, r.start.as_deref().unwrap().parse().unwrap());
        }
    }
    *model.params()
}

fn vr(import: &Fmi2Import, name: &str) -> u32 {
    let md = import.model_description();
    md.model_variables
        .variables
        .iter()
        .find(|v| v.name == name)
        .unwrap_or_else(|| panic!("{name}"))
        .value_reference
}

#[test]
fn fmi_crate_cosimulation_equals_the_native_bench() {
    let plant_fmu = fmu("EmbPlant");
    let estimator_fmu = fmu("EmbForceEstimator");
    let params = start_parameters(&estimator_fmu);
    let native = virtual_bench::record(Profile::Stepwise, &PlantParams::default(), &params);

    let plant_import: Fmi2Import = fmi::import::from_path(&plant_fmu).unwrap();
    let est_import: Fmi2Import = fmi::import::from_path(&estimator_fmu).unwrap();
    let mut plant = plant_import.instantiate_cs("plant", false, false).unwrap();
    let mut est = est_import
        .instantiate_cs("estimator", false, false)
        .unwrap();
    for inst in [&mut plant as &mut dyn Init, &mut est] {
        inst.init();
    }
    let demand = vr(&plant_import, "force_demand");
    let plant_out = [
        "motor_angle",
        "motor_current_q",
        "motor_speed",
        "clamp_force",
        "clamp_force_sensor",
    ]
    .map(|n| vr(&plant_import, n));
    let est_in = ["motor_angle", "motor_current_q"].map(|n| vr(&est_import, n));
    let est_out =
        ["clamp_force", "clamp_force_stiffness", "clamp_force_torque"].map(|n| vr(&est_import, n));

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
