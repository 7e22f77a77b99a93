//! Calibration on the virtual bench, end to end: identification, GA tuning on the stepwise
//! recording against the force sensor, the method's table on fresh recordings against the exact
//! force; determinism of the GA; `emb-calibrate all --recording` on a log of another brake; and
//! the command-line tool's handling of bad input.

use std::path::Path;
use std::process::Command;
use std::sync::OnceLock;

use calibration::recording::{Column, Recording};
use calibration::report::{evaluate, Row};
use calibration::tune::{tune, GeneScale, TuneOptions, Tuning};
use calibration::virtual_bench::record;
use calibration::virtual_bench::ABS_MODULATION;
use calibration::{bandwidths, calibrate, Reference, BANDWIDTHS, STANDSTILL_SPEEDS};
use emb_force::estimator::EstimatorParams;
use estimator_fmu::parameters;
use plant::{PlantParams, Profile};
use serde_json::Value;

/// The measured improvement of the tuned filter over the untuned one and over the better single
/// model [%], per profile (README, Results; negative: the tuned filter is worse); the method
/// reports 21.44 % over the untuned filter. Asserted to within [`MARGIN_TOLERANCE`] below, so
/// that a change that costs accuracy fails.
const MEASURED_MARGINS: [(Profile, f64, f64); 4] = [
    (Profile::Stepwise, 25.48, 11.31),
    (Profile::Abs, 34.48, -9.00),
    (Profile::Panic, -19.79, 4.47),
    (Profile::Random, -24.44, -0.23),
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
    let modulation = (profile == Profile::Abs).then_some(ABS_MODULATION);
    let held_out = profile != Profile::Stepwise;
    let (row, _) = evaluate(&rec, &tuned, None, held_out, Reference::Exact, modulation).unwrap();
    println!("{row:?}");
    row
}

#[test]
fn stepwise_tuned_filter_beats_both_models_by_the_measured_margins() {
    let r = row(Profile::Stepwise);
    assert_eq!(r.samples, 160_000);
    assert!(r.tuned < r.stiffness && r.tuned < r.torque_balance, "{r:?}");
    assert_measured_margins(Profile::Stepwise, &r);
    // The measured figures (README, Results), as a regression guard.
    assert!(
        (r.tuned - 384.80).abs() < 0.01 && (r.stiffness - 433.88).abs() < 0.01,
        "{r:?}"
    );
    // The errors an engineer looks at (measured: max 1777 N, bias +6.8 N, p95 788.3 N, delay
    // 1.45 ms: the 1 ms force-sensor lag of the tuning reference plus the filter's own).
    assert!((1760.0..1790.0).contains(&r.max_error), "{r:?}");
    assert!((0.0..15.0).contains(&r.mean_bias), "{r:?}");
    assert!((780.0..800.0).contains(&r.p95_error), "{r:?}");
    assert!((1.3..1.6).contains(&r.delay_ms), "{r:?}");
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

/// The profiles the tuning never saw, each by its measured margins ([`MEASURED_MARGINS`]):
/// the fixed blend tuned on `stepwise` keeps its gain on `panic` but not on the modulated
/// `abs` and `random`, where the models' errors correlate otherwise.
#[test]
fn held_out_profiles_keep_the_measured_margins() {
    for profile in [Profile::Abs, Profile::Panic, Profile::Random] {
        let r = row(profile);
        assert!(r.held_out, "{r:?}");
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

/// Runs `emb-calibrate` with `args`, asserting success; returns its stdout.
fn succeeds(args: &[&str]) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_emb-calibrate"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    String::from_utf8_lossy(&run.stdout).into_owned()
}

/// The report.json of an output directory.
fn report_json(out: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap()
}

/// The files of a directory, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn all_writes_the_parameter_file_the_tables_and_the_plots() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let stdout = succeeds(&["all", "--out-dir", out.to_str().unwrap()]);
    assert!(stdout.contains("| bench:stepwise | 160000 |"), "{stdout}");
    assert!(
        stdout.contains("| bench:abs | clamp_force | "),
        "the errors table: {stdout}"
    );
    // Nothing but the outputs: no temporary file is left behind.
    let mut expected: Vec<String> = [
        "params.json",
        "report.json",
        "report.md",
        "stepwise-zoom.png",
    ]
    .map(str::to_owned)
    .into();
    for profile in Profile::ALL {
        expected.extend([format!("{profile}.png"), format!("{profile}-scatter.png")]);
    }
    expected.sort();
    assert_eq!(files(&out), expected);
    let params = parameters::read(&out.join("params.json")).unwrap();
    // The method's calibration, and the adaptive mode's torque curve and noise tuned on the same
    // stepwise recording (estimator_mode stays 0).
    let stepwise = record(
        Profile::Stepwise,
        &PlantParams::default(),
        &EstimatorParams::DOCUMENTED,
    );
    let adaptive = calibration::adaptive::tune_adaptive(
        &stepwise,
        &calibrated().params,
        Reference::Sensor,
        &options().ga,
    )
    .unwrap();
    let mut expected = calibrated().params;
    expected.adaptive = adaptive.params.adaptive;
    expected.adaptive.estimator_mode = 0;
    assert_eq!(params, expected);
    let report = report_json(&out);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), Profile::ALL.len());
    // Made on the default plant; the method's exact GA settings reported beside the baked ones.
    assert_eq!(report["plant"], serde_json::json!([]));
    assert_eq!(report["logs"], serde_json::json!([]));
    assert_eq!(
        report["method_tuning"]["options"],
        serde_json::to_value(TuneOptions::default()).unwrap()
    );
    assert!(rows.iter().all(|r| r["method_settings"].is_f64()));
    let stepwise = row(Profile::Stepwise);
    assert_eq!(rows[0]["tuned"].as_f64().unwrap(), stepwise.tuned);
    assert_eq!(rows[0]["p95_error"].as_f64().unwrap(), stepwise.p95_error);
    for r in rows {
        assert_eq!(r["reference"], "clamp_force");
        // The modulation delay on abs only.
        assert_eq!(
            r["modulation_delay_ms"].is_f64(),
            r["recording"] == "bench:abs",
            "{r}"
        );
    }
}

// ----- your own brake: a log of another plant -----

/// A log as a test rig might write it: `profile` on the virtual bench with a 20 % stiffer
/// caliper, every 5th sample (1 kHz), time in ms, `;` between the fields, a comment line on top.
fn brake_log(dir: &Path, profile: Profile) -> std::path::PathBuf {
    let plant = plant_fmu::plant_params(&["stiffness_scale=1.2".to_owned()]).unwrap();
    let rec = record(profile, &plant, &EstimatorParams::DOCUMENTED);
    let columns = [
        Column::Time,
        Column::ForceDemand,
        Column::MotorAngle,
        Column::MotorCurrentQ,
        Column::ClampForce,
        Column::ClampForceSensor,
    ];
    let mut text = format!(
        "# {profile} on a stiffer caliper, 1 kHz\n{}\n",
        columns.map(Column::name).join(";")
    );
    for k in (0..rec.len()).step_by(5) {
        let fields = columns.map(|c| {
            let v = rec.column(c).unwrap()[k];
            format!("{:?}", if c == Column::Time { 1e3 * v } else { v })
        });
        text += &fields.join(";");
        text += "\n";
    }
    let path = dir.join(format!("{profile}.csv"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The stepwise and ramp logs of [`brake_log`], written once.
fn brake_logs() -> &'static (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    static LOGS: OnceLock<(tempfile::TempDir, std::path::PathBuf, std::path::PathBuf)> =
        OnceLock::new();
    LOGS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let stepwise = brake_log(dir.path(), Profile::Stepwise);
        let ramp = brake_log(dir.path(), Profile::Ramp);
        (dir, stepwise, ramp)
    })
}

/// The cubic of Eq. (14) `a3 th^3 + a2 th^2 + a1 th` at `th` rad past contact [N].
fn cubic(p: &Value, th: f64) -> f64 {
    let s = &p["stiffness"];
    let a = |name: &str| s[name].as_f64().unwrap();
    (a("a3") * th + a("a2")) * th * th + a("a1") * th
}

#[test]
fn all_on_a_1_khz_log_of_a_stiffer_brake_tunes_at_the_logs_period() {
    let (_dir, stepwise, ramp) = brake_logs();
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("report");
    let stdout = succeeds(&[
        "all",
        "--recording",
        stepwise.to_str().unwrap(),
        "--ramp",
        ramp.to_str().unwrap(),
        "--time-unit",
        "ms",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    // The log report: format, delimiter, period.
    assert!(
        stdout.contains(&format!(
            "{}: CSV (';'), 32000 rows, time in ms",
            stepwise.display()
        )),
        "{stdout}"
    );
    assert_eq!(
        files(&out),
        [
            "params.json",
            "ramp-scatter.png",
            "ramp.png",
            "report.json",
            "report.md",
            "stepwise-scatter.png",
            "stepwise.png"
        ]
    );
    let report = report_json(&out);
    let tuned = &report["tuned"];
    // The estimator runs at the log's period, with the one bandwidth allowed there.
    assert_eq!(tuned["sample_period"], 1e-3);
    assert_eq!(tuned["differentiator_bandwidth"], 300.0);
    assert_eq!(bandwidths(1e-3), [300.0]);
    assert_eq!(
        report["candidates"].as_array().unwrap().len(),
        STANDSTILL_SPEEDS.len()
    );
    let logs = report["logs"].as_array().unwrap();
    assert_eq!(logs.len(), 2);
    assert_eq!(logs[0]["report"]["sample_period"], 1e-3);
    assert_eq!(logs[0]["report"]["samples"], 32000);
    assert_eq!(logs[0]["report"]["delimiter"], ";");
    // The stiffer caliper: about 1.2 times the force of the default plant's fit at 15 and
    // 20 rad past contact (measured 1.16, 1.18; nearer contact the fitted contact angles
    // absorb part of the difference: 1.05 at 5 rad).
    let default = serde_json::to_value(calibrated().params).unwrap();
    for th in [15.0, 20.0] {
        let ratio = cubic(tuned, th) / cubic(&default, th);
        assert!((1.1..1.3).contains(&ratio), "{th} rad: {ratio}");
    }
    // Against the sensor (the tuning's reference) and the exact force the log also holds.
    let rows = report["rows"].as_array().unwrap();
    let by = |recording: &Path, reference: &str| {
        rows.iter()
            .find(|r| r["recording"] == recording.to_str().unwrap() && r["reference"] == reference)
            .unwrap_or_else(|| panic!("no row {} against {reference}", recording.display()))
    };
    assert_eq!(rows.len(), 4);
    for r in [
        by(stepwise, "clamp_force_sensor"),
        by(stepwise, "clamp_force"),
        by(ramp, "clamp_force"),
    ] {
        let f = |name: &str| r[name].as_f64().unwrap();
        assert_eq!(
            r["samples"],
            if r["recording"] == stepwise.to_str().unwrap() {
                32000
            } else {
                12000
            }
        );
        assert!(
            f("tuned") < f("stiffness") && f("tuned") < f("torque_balance"),
            "{r}"
        );
        assert!(f("tuned") < 450.0, "{r}");
        assert!(
            f("p95_error") < f("max_error") && f("mean_bias").abs() < f("tuned"),
            "{r}"
        );
        // The measured gains over the better model (stepwise 10.8 %, ramp 20.9 %; tuned
        // 410-413 N on stepwise, 298 N on ramp). A step has a sharp correlation peak (a delay of
        // 1.5-2.5 ms: the sensor's 1 ms lag, the 1 ms samples), the slow triangle a flat one.
        if r["recording"] == stepwise.to_str().unwrap() {
            assert!(f("improvement_vs_best_model") > 5.0, "{r}");
            assert!((1.0..3.0).contains(&f("delay_ms")), "{r}");
        } else {
            assert!(f("improvement_vs_best_model") > 15.0, "{r}");
        }
    }
    assert_eq!(report["tuning"]["reference"], "clamp_force_sensor");
    assert_eq!(report["tuning"]["options"]["scale"], "log");
    assert_eq!(report["method_tuning"]["options"]["scale"], "linear");
    let params = parameters::read(&out.join("params.json")).unwrap();
    assert_eq!(serde_json::to_value(params).unwrap(), *tuned);

    // The tuned file evaluates on the same log as `all` did.
    let table = succeeds(&[
        "evaluate",
        "--params",
        out.join("params.json").to_str().unwrap(),
        "--time-unit",
        "ms",
        stepwise.to_str().unwrap(),
    ]);
    let tuned_rmse = by(stepwise, "clamp_force")["tuned"].as_f64().unwrap();
    assert!(
        table.contains(&format!(
            "| {} against clamp_force | 32000 |",
            stepwise.display()
        )) && table.contains(&format!(" {tuned_rmse:.3} |")),
        "{table}"
    );
}

#[test]
fn all_on_a_log_fits_to_the_reference_column_given() {
    let dir = tempfile::tempdir().unwrap();
    let abs = brake_log(dir.path(), Profile::Abs);
    let out = dir.path().join("report");
    succeeds(&[
        "all",
        "--recording",
        abs.to_str().unwrap(),
        "--time-unit",
        "ms",
        "--reference",
        "clamp_force",
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    let report = report_json(&out);
    assert_eq!(report["tuning"]["reference"], "clamp_force");
    assert_eq!(report["method_tuning"]["reference"], "clamp_force");
    // The friction half-band from the dynamic log itself (abs swings between apply and
    // release); one row, against the exact force.
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["reference"], "clamp_force");
    assert!(
        rows[0]["improvement_vs_best_model"].as_f64().unwrap() > 0.0,
        "{}",
        rows[0]
    );
    let candidates = report["candidates"].as_array().unwrap();
    let best = candidates
        .iter()
        .map(|c| c["tuned"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(report["tuning"]["objective"].as_f64().unwrap(), best);
}

#[test]
fn all_on_a_log_takes_a_partial_base_file_and_the_defaults_for_the_rest() {
    let (_dir, stepwise, ramp) = brake_logs();
    let dir = tempfile::tempdir().unwrap();
    let base = dir.path().join("base.json");
    std::fs::write(&base, r#"{"current_limit": 150.0, "inertia": 5e-6}"#).unwrap();
    let out = dir.path().join("report");
    succeeds(&[
        "all",
        "--recording",
        stepwise.to_str().unwrap(),
        "--ramp",
        ramp.to_str().unwrap(),
        "--time-unit",
        "ms",
        "--base",
        base.to_str().unwrap(),
        "--out-dir",
        out.to_str().unwrap(),
    ]);
    let tuned = parameters::read(&out.join("params.json")).unwrap();
    let d = EstimatorParams::DOCUMENTED;
    assert_eq!(tuned.current_limit, 150.0);
    assert_eq!(tuned.torque_balance.inertia, 5e-6);
    assert_eq!(tuned.angle_limit, d.angle_limit);
    assert_eq!(
        tuned.torque_balance.torque_constant,
        d.torque_balance.torque_constant
    );
    assert_eq!(tuned.torque_balance.gear_gain, d.torque_balance.gear_gain);
    assert_eq!(tuned.sample_period, 1e-3);

    // An unknown name in the base file fails before anything is written.
    std::fs::write(&base, r#"{"curent_limit": 150.0}"#).unwrap();
    let out = dir.path().join("refused");
    let err = fails(
        &[
            "all",
            "--recording",
            stepwise.to_str().unwrap(),
            "--time-unit",
            "ms",
            "--base",
            base.to_str().unwrap(),
            "--out-dir",
            out.to_str().unwrap(),
        ],
        &out,
    );
    assert!(err.contains("current_limit"), "{err}");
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
    parameters::write(&params, &EstimatorParams::DOCUMENTED).unwrap();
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
            ramp_csv(d, "text.csv", 500, |l| {
                let mut f: Vec<String> = l[7].split(',').map(str::to_owned).collect();
                f[1] = "abc".into();
                l[7] = f.join(",");
            }),
            "data row 7 (line 8), column 'motor_angle': 'abc': not a number",
            "",
        ),
        (
            ramp_csv(d, "nan-time.csv", 500, |l| {
                let mut f: Vec<String> = l[7].split(',').map(str::to_owned).collect();
                f[0] = "NaN".into();
                l[7] = f.join(",");
            }),
            "data row 7 (line 8), column 'time': 'NaN': NaN is not allowed in 'time'",
            "",
        ),
        (
            ramp_csv(d, "backwards.csv", 500, |l| l.swap(10, 11)),
            "data row 11 (line 12), column 'time': ",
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
            "data row 21 (line 22), column 'time': ",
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

    // A NaN angle is a bad sample the estimator skips: kept, counted and reported.
    let nan = ramp_csv(d, "nan-angle.csv", 500, |l| {
        let mut f: Vec<String> = l[7].split(',').map(str::to_owned).collect();
        f[1] = "NaN".into();
        l[7] = f.join(",");
    });
    let stdout = succeeds(&[
        "evaluate",
        "--params",
        params.to_str().unwrap(),
        nan.to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("motor_angle: 1 NaN or empty samples (first at 0.0012"),
        "{stdout}"
    );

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
    parameters::read(&out).unwrap();

    // A log without the reference: `all --recording` writes nothing.
    let no_sensor = ramp_csv(d, "no-sensor.csv", 500, |l| {
        for line in l.iter_mut() {
            *line = line.rsplit_once(',').unwrap().0.to_owned();
        }
    });
    let report = d.join("log-report");
    let err = fails(
        &[
            "all",
            "--recording",
            no_sensor.to_str().unwrap(),
            "--out-dir",
            report.to_str().unwrap(),
        ],
        &report,
    );
    assert!(
        err.starts_with(&format!(
            "emb-calibrate: {}: required column 'clamp_force_sensor' is missing from the header",
            no_sensor.display()
        )),
        "{err}"
    );
    let err = fails(
        &[
            "all",
            "--column",
            "time=t",
            "--out-dir",
            report.to_str().unwrap(),
        ],
        &report,
    );
    assert!(err.contains("give it with --recording"), "{err}");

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
