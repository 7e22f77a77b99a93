//! Calibration on the virtual bench, end to end: identification, GA tuning on the stepwise
//! recording against the force sensor, the method's table on fresh recordings against the exact
//! force; determinism of the GA; and the command-line tool's handling of bad input.

use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use calibration::recording::{Column, Recording};
use calibration::report::{evaluate, Row};
use calibration::tune::{tune, GeneScale, TuneOptions, Tuning};
use calibration::virtual_bench::record;
use calibration::{calibrate, Reference, BANDWIDTHS, STANDSTILL_SPEEDS};
use emb_force::estimator::EstimatorParams;
use plant::{PlantParams, Profile};

/// The measured improvement of the tuned filter over the untuned one and over the better single
/// model (the stiffness model) [%], per profile (README, Results); the method reports 21.44 %
/// over the untuned filter. Asserted to within [`MARGIN_TOLERANCE`] below.
const MEASURED_MARGINS: [(Profile, f64, f64); 4] = [
    (Profile::Stepwise, 82.39, 9.22),
    (Profile::Abs, 68.67, 14.33),
    (Profile::Panic, 84.32, 4.96),
    (Profile::Random, 75.13, 17.06),
];

/// How far a margin may fall below its measured value [percentage points].
const MARGIN_TOLERANCE: f64 = 2.0;

/// Asserts the row's margins over the untuned filter and over the better single model against
/// the measured ones of its profile.
fn assert_measured_margins(profile: Profile, r: &Row) {
    let &(_, untuned, best_model) = MEASURED_MARGINS
        .iter()
        .find(|(p, _, _)| *p == profile)
        .unwrap();
    assert!(
        r.improvement_vs_untuned >= untuned - MARGIN_TOLERANCE,
        "{profile}: {:.2} % over the untuned filter, measured {untuned} %: {r:?}",
        r.improvement_vs_untuned
    );
    assert!(
        r.improvement_vs_best_model >= best_model - MARGIN_TOLERANCE,
        "{profile}: {:.2} % over the better model, measured {best_model} %: {r:?}",
        r.improvement_vs_best_model
    );
}

/// The options `emb-calibrate all` tunes with: the method's GA on log-scale genes.
fn options() -> TuneOptions {
    TuneOptions {
        scale: GeneScale::Log,
        ..TuneOptions::default()
    }
}

/// Identification on the virtual bench's `stepwise` and `ramp` and tuning on `stepwise` at every
/// candidate differentiator bandwidth, the best kept, as `all` does.
fn calibrated() -> &'static Tuning {
    static TUNING: OnceLock<Tuning> = OnceLock::new();
    TUNING.get_or_init(|| {
        let (plant, base) = (PlantParams::default(), EstimatorParams::DOCUMENTED);
        let stepwise = record(Profile::Stepwise, &plant, &base);
        let ramp = record(Profile::Ramp, &plant, &base);
        calibrate(
            &stepwise,
            &ramp,
            &base,
            Reference::Sensor,
            &options(),
            (&STANDSTILL_SPEEDS, &BANDWIDTHS),
            |_, _| {},
        )
        .unwrap()
        .tuning
    })
}

/// The table row of a fresh recording of `profile` with the tuned estimator.
fn row(profile: Profile) -> Row {
    let tuned = calibrated().params;
    let rec = record(profile, &PlantParams::default(), &tuned);
    let (row, _) = evaluate(&rec, &tuned, None, profile != Profile::Stepwise).unwrap();
    println!("{row:?}");
    row
}

#[test]
fn stepwise_tuned_filter_beats_both_models_and_the_untuned_filter_by_the_measured_margins() {
    let r = row(Profile::Stepwise);
    assert_eq!(r.samples, 160_000);
    assert!(r.tuned < r.stiffness && r.tuned < r.torque_balance, "{r:?}");
    assert_measured_margins(Profile::Stepwise, &r);
    // The measured figures (README, Results), as a regression guard.
    assert!(
        (r.tuned - 125.48).abs() < 0.01 && (r.stiffness - 138.22).abs() < 0.01,
        "{r:?}"
    );
    let t = calibrated();
    assert!(t.scan.reachable_optimum, "{:?}", t.scan);
    // The GA lands on the scan's optimum of Q/R to within its flatness.
    assert!(
        (t.rmse - t.scan.best_rmse).abs() < 1e-3 * t.scan.best_rmse,
        "{} vs {:?}",
        t.rmse,
        t.scan
    );
}

/// The profiles the tuning never saw, each by its measured margins ([`MEASURED_MARGINS`]).
#[test]
fn held_out_profiles_tuned_filter_beats_both_models_and_the_untuned_filter_by_the_measured_margins()
{
    for profile in [Profile::Abs, Profile::Panic, Profile::Random] {
        let r = row(profile);
        assert!(r.held_out, "{r:?}");
        assert!(r.tuned < r.stiffness && r.tuned < r.torque_balance, "{r:?}");
        assert_measured_margins(profile, &r);
    }
}

#[test]
fn tuning_is_deterministic_for_a_seed_whatever_the_number_of_threads() {
    let plant = PlantParams::default();
    let p = calibrated().params;
    let rec = record(Profile::Panic, &plant, &p);
    let opts = TuneOptions {
        ga: ga::GaOptions {
            seed: 7,
            ..Default::default()
        },
        ..TuneOptions::default()
    };
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| tune(&rec, &p, Reference::Sensor, &opts, |_| {}).unwrap())
    };
    let (one, two, again) = (run(1), run(2), run(2));
    assert_eq!(one, two);
    assert_eq!(two, again);
    let other = tune(
        &rec,
        &p,
        Reference::Sensor,
        &TuneOptions {
            ga: ga::GaOptions {
                seed: 8,
                ..opts.ga.clone()
            },
            ..opts
        },
        |_| {},
    );
    assert_ne!(other.unwrap().ga, one.ga);
}

#[test]
fn all_writes_the_parameter_file_the_table_and_the_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let run = Command::new(env!("CARGO_BIN_EXE_emb-calibrate"))
        .args(["all", "--out-dir"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(stdout.contains("| bench:stepwise | 160000 |"), "{stdout}");
    for file in [
        "params.json",
        "report.md",
        "report.json",
        "stepwise.png",
        "stepwise-zoom.png",
        "abs.png",
        "panic.png",
        "random.png",
        "ramp.png",
    ] {
        assert!(out.join(file).is_file(), "{file} missing");
    }
    let params = calibration::read_params(&out.join("params.json")).unwrap();
    assert_eq!(params, calibrated().params);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 5);
    // Made on the default plant; the method's exact GA settings reported beside the baked ones.
    assert_eq!(report["plant"], serde_json::json!([]));
    assert_eq!(
        report["method_tuning"]["options"],
        serde_json::to_value(TuneOptions::default()).unwrap()
    );
    assert!(rows.iter().all(|r| r["method_settings"].is_f64()));
    assert_eq!(
        rows[0]["tuned"].as_f64().unwrap(),
        row(Profile::Stepwise).tuned
    );
    // Nothing but the outputs: no temporary file is left behind.
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 9);
}

// ----- bad input -----

/// A valid recording of `n` samples: the first part of the virtual bench's `ramp` (apply only up
/// to about 1.5 s), with the columns a test-rig file has.
fn ramp_csv(
    dir: &Path,
    name: &str,
    n: usize,
    edit: impl FnOnce(&mut Vec<String>),
) -> std::path::PathBuf {
    static RAMP: OnceLock<Recording> = OnceLock::new();
    let rec = RAMP.get_or_init(|| {
        record(
            Profile::Ramp,
            &PlantParams::default(),
            &EstimatorParams::DOCUMENTED,
        )
    });
    let columns = [
        Column::Time,
        Column::MotorAngle,
        Column::MotorCurrentQ,
        Column::ClampForce,
        Column::ClampForceSensor,
    ];
    let mut lines = vec![columns.map(Column::name).join(",")];
    for k in 0..n {
        lines.push(
            columns
                .map(|c| format!("{:?}", rec.column(c).unwrap()[k]))
                .join(","),
        );
    }
    edit(&mut lines);
    let path = dir.join(name);
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

/// Runs the tool and returns its stderr, asserting failure and that `out` was not written.
fn fails(args: &[&str], out: &Path) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_emb-calibrate"))
        .args(args)
        .output()
        .unwrap();
    assert!(!run.status.success(), "{args:?} succeeded");
    assert!(!out.exists(), "{} was written", out.display());
    let dir = out.parent().unwrap();
    assert!(
        std::fs::read_dir(dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with(".tmp-")),
        "temporary file left"
    );
    String::from_utf8_lossy(&run.stderr).into_owned()
}

#[test]
fn bad_recordings_are_refused_naming_file_row_and_column_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out.json");
    let params = d.join("params.json");
    calibration::write_params(&params, &EstimatorParams::DOCUMENTED).unwrap();
    let cases: Vec<(std::path::PathBuf, &str, &str)> = vec![
        (
            ramp_csv(d, "missing.csv", 500, |l| {
                for line in l.iter_mut() {
                    *line = line
                        .split(',')
                        .enumerate()
                        .filter(|(i, _)| *i != 2)
                        .map(|(_, f)| f)
                        .collect::<Vec<_>>()
                        .join(",");
                }
            }),
            "required column 'motor_current_q' is missing from the header",
            "",
        ),
        (
            ramp_csv(d, "nan2.csv", 500, |l| {
                let mut f: Vec<String> = l[7].split(',').map(str::to_owned).collect();
                f[1] = "NaN".into();
                l[7] = f.join(",");
            }),
            "data row 7, column 'motor_angle': 'NaN': NaN is not allowed",
            "",
        ),
        (
            ramp_csv(d, "backwards.csv", 500, |l| l.swap(10, 11)),
            "data row 11, column 'time': ",
            "is before the previous row's",
        ),
        (
            ramp_csv(d, "duplicate.csv", 500, |l| {
                let t = l[20].split(',').next().unwrap().to_owned();
                let rest: Vec<&str> = l[21].split(',').skip(1).collect();
                l[21] = std::iter::once(t.as_str())
                    .chain(rest)
                    .collect::<Vec<_>>()
                    .join(",");
            }),
            "data row 21, column 'time': ",
            "duplicates the previous row's",
        ),
        (
            ramp_csv(d, "short.csv", 50, |_| {}),
            "50 data rows, at least 100 are needed",
            "",
        ),
    ];
    for (csv, message, also) in &cases {
        let path = csv.to_str().unwrap();
        let tune = fails(
            &[
                "tune",
                "--recording",
                path,
                "--params",
                params.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
            ],
            &out,
        );
        let evaluate = fails(
            &["evaluate", "--params", params.to_str().unwrap(), path],
            &out,
        );
        for err in [tune, evaluate] {
            assert!(
                err.starts_with(&format!("emb-calibrate: {path}: {message}")) && err.contains(also),
                "{err}"
            );
        }
    }

    // A ramp that applies but never releases.
    let dynamic = ramp_csv(d, "dynamic.csv", 60_000, |_| {});
    let apply_only = ramp_csv(d, "apply-only.csv", 7_500, |_| {});
    let err = fails(
        &[
            "identify",
            "--stiffness",
            dynamic.to_str().unwrap(),
            "--ramp",
            apply_only.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        &out,
    );
    assert!(
        err.starts_with(&format!(
            "emb-calibrate: {}: no release in the ramp",
            apply_only.display()
        )),
        "{err}"
    );
    // The same files identify once the ramp is whole.
    let run = Command::new(env!("CARGO_BIN_EXE_emb-calibrate"))
        .args([
            "identify",
            "--stiffness",
            dynamic.to_str().unwrap(),
            "--ramp",
            dynamic.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    calibration::read_params(&out).unwrap();

    // A plant variant the plant FMU would refuse.
    let report = d.join("report");
    let err = fails(
        &[
            "all",
            "--out-dir",
            report.to_str().unwrap(),
            "--set-plant",
            "friction_scale=-1",
        ],
        &report,
    );
    assert!(
        err.starts_with(
            "emb-calibrate: --set-plant friction_scale=-1: outside the parameter's range"
        ),
        "{err}"
    );
}
