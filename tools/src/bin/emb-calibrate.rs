//! `emb-calibrate`: identification of the two models, GA tuning of Q and R and the method's RMSE
//! table, from test-rig recordings or end to end on the built-in virtual bench (`all`); and the
//! timing of the GA (`bench`).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use calibration::identify::{identify, Identification};
use calibration::recording::{Column, Recording};
use calibration::report::{self, Report, Row, Traces, TuningSummary};
use calibration::tune::{tune, GeneScale, TuneOptions, Tuning};
use calibration::virtual_bench::record;
use calibration::{
    calibrate, read_params, write_params, CalibrationError, Reference, BANDWIDTHS,
    STANDSTILL_SPEEDS,
};
use clap::{Args, Parser, Subcommand, ValueEnum};
use emb_force::estimator::EstimatorParams;
use ga::{GaOptions, Generation};
use indicatif::{ProgressBar, ProgressStyle};
use plant::{PlantParams, Profile};
use plant_fmu::plant_params;

#[derive(Parser)]
#[command(
    about = "Calibrate the virtual clamping-force sensor: identify the models, GA-tune Q and R, evaluate"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Identify Eq. (14) and its contact angle on a dynamic recording and the friction half-band
    /// of Eq. (9)-(10) on an apply/release ramp; write the parameter file.
    Identify {
        /// Dynamic recording (time, motor_angle, motor_current_q and the reference force).
        #[arg(long)]
        stiffness: PathBuf,
        /// Apply/release ramp recording.
        #[arg(long)]
        ramp: PathBuf,
        /// Parameter file to start from (default: the documented defaults).
        #[arg(long)]
        base: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = RefArg::Sensor)]
        reference: RefArg,
        #[arg(long)]
        out: PathBuf,
    },
    /// GA-tune Q and R of a parameter file on a recording; write the tuned parameter file.
    Tune {
        #[arg(long)]
        recording: PathBuf,
        #[arg(long)]
        params: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, value_enum, default_value_t = RefArg::Sensor)]
        reference: RefArg,
        #[command(flatten)]
        ga: GaArgs,
        /// Genes are Q and R themselves (the method) or their decimal logarithms.
        #[arg(long, value_enum, default_value_t = ScaleArg::Linear)]
        scale: ScaleArg,
    },
    /// Print the method's table for a parameter file on recordings holding the exact force.
    Evaluate {
        #[arg(long)]
        params: PathBuf,
        #[arg(required = true)]
        recordings: Vec<PathBuf>,
    },
    /// The whole job on the built-in virtual bench: record ramp and stepwise, identify, tune on
    /// stepwise against the force sensor, evaluate on every profile; write params.json,
    /// report.md, report.json and the plots to the output directory. The report also gives what
    /// the GA with the method's exact settings reaches on the same recording.
    All {
        #[arg(long)]
        out_dir: PathBuf,
        #[command(flatten)]
        ga: GaArgs,
        /// Genes are Q and R themselves (the method) or their decimal logarithms (see
        /// docs/calibration.md for why this is the default here).
        #[arg(long, value_enum, default_value_t = ScaleArg::Log)]
        scale: ScaleArg,
        #[command(flatten)]
        plant: PlantArgs,
    },
    /// Time GA runs with the given settings on the 160,000-sample stepwise recording of the
    /// virtual bench.
    Bench {
        #[arg(long, default_value_t = 5)]
        runs: usize,
        #[command(flatten)]
        ga: GaArgs,
        #[arg(long, value_enum, default_value_t = ScaleArg::Linear)]
        scale: ScaleArg,
        #[command(flatten)]
        plant: PlantArgs,
    },
}

/// The plant variant of the virtual bench.
#[derive(Args)]
struct PlantArgs {
    /// A plant FMU parameter (name as in EmbPlant's modelDescription.xml); repeatable.
    #[arg(long = "set-plant", value_name = "NAME=VALUE")]
    set_plant: Vec<String>,
}

#[derive(Clone, Copy, ValueEnum)]
enum RefArg {
    /// The rig's force sensor (clamp_force_sensor).
    Sensor,
    /// The exact force (clamp_force; a virtual bench only).
    Exact,
}

#[derive(Clone, Copy, ValueEnum)]
enum ScaleArg {
    Linear,
    Log,
}

/// The GA settings; the defaults are the method's (Section V.B).
#[derive(Args)]
struct GaArgs {
    #[arg(long, default_value_t = GaOptions::default().population)]
    population: usize,
    #[arg(long, default_value_t = GaOptions::default().generations)]
    generations: usize,
    #[arg(long, default_value_t = GaOptions::default().crossover_probability)]
    crossover: f64,
    #[arg(long, default_value_t = GaOptions::default().mutation_probability)]
    mutation: f64,
    #[arg(long, default_value_t = GaOptions::default().selective_pressure)]
    selective_pressure: f64,
    #[arg(long, default_value_t = GaOptions::default().generation_gap)]
    generation_gap: f64,
    /// Lower end of the initial (and search) range of Q and R.
    #[arg(long, default_value_t = GaOptions::default().initial_range.0)]
    range_min: f64,
    /// Upper end of the initial (and search) range of Q and R.
    #[arg(long, default_value_t = GaOptions::default().initial_range.1)]
    range_max: f64,
    /// Breeder GA mutation range as a fraction of the search range.
    #[arg(long, default_value_t = GaOptions::default().mutation_range)]
    mutation_range: f64,
    /// Breeder GA precision k.
    #[arg(long, default_value_t = GaOptions::default().mutation_precision)]
    mutation_precision: u32,
    /// Stop once (worst - best)/best of the population is at most this; 0 disables it.
    #[arg(long, default_value_t = GaOptions::default().convergence_tolerance)]
    convergence_tolerance: f64,
    #[arg(long, default_value_t = GaOptions::default().seed)]
    seed: u64,
}

impl GaArgs {
    fn options(&self, scale: ScaleArg) -> TuneOptions {
        TuneOptions {
            ga: GaOptions {
                population: self.population,
                generations: self.generations,
                crossover_probability: self.crossover,
                mutation_probability: self.mutation,
                selective_pressure: self.selective_pressure,
                generation_gap: self.generation_gap,
                initial_range: (self.range_min, self.range_max),
                mutation_range: self.mutation_range,
                mutation_precision: self.mutation_precision,
                convergence_tolerance: self.convergence_tolerance,
                seed: self.seed,
            },
            scale: match scale {
                ScaleArg::Linear => GeneScale::Linear,
                ScaleArg::Log => GeneScale::Log,
            },
        }
    }
}

fn reference(r: RefArg) -> Reference {
    match r {
        RefArg::Sensor => Reference::Sensor,
        RefArg::Exact => Reference::Exact,
    }
}

fn main() -> ExitCode {
    match run(Cli::parse().command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("emb-calibrate: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Identify {
            stiffness,
            ramp,
            base,
            reference: r,
            out,
        } => {
            let base = base
                .as_deref()
                .map_or(Ok(EstimatorParams::DOCUMENTED), read_params)?;
            let r = reference(r);
            let dynamic = Recording::read(&stiffness, &[r.column()])?;
            let ramp = Recording::read(&ramp, &[r.column()])?;
            let id = identify(&dynamic, &ramp, &base, r)?;
            print_identification(&id);
            Ok(write_params(&out, &id.params)?)
        }
        Command::Tune {
            recording,
            params,
            out,
            reference: r,
            ga,
            scale,
        } => {
            let base = read_params(&params)?;
            let r = reference(r);
            let rec = Recording::read(&recording, &[r.column()])?;
            let (tuning, wall) = run_ga(&rec, &base, r, &ga.options(scale))?;
            print_tuning(&tuning, wall);
            Ok(write_params(&out, &tuning.params)?)
        }
        Command::Evaluate { params, recordings } => {
            let p = read_params(&params)?;
            let recs = recordings
                .iter()
                .map(|path| Recording::read(path, &[Column::ClampForce]))
                .collect::<Result<Vec<_>, _>>()?;
            let rows = recs
                .iter()
                .map(|rec| report::evaluate(rec, &p, None, false).map(|(row, _)| row))
                .collect::<Result<Vec<Row>, _>>()?;
            print!(
                "{}",
                Report {
                    plant: None,
                    tuned: p,
                    untuned: report::untuned(&p),
                    rows,
                    tuning: None,
                    method_tuning: None,
                    candidates: None,
                }
                .markdown()
            );
            Ok(())
        }
        Command::All {
            out_dir,
            ga,
            scale,
            plant,
        } => all(&out_dir, &ga.options(scale), &plant.set_plant),
        Command::Bench {
            runs,
            ga,
            scale,
            plant,
        } => Ok(bench(
            runs,
            &ga.options(scale),
            &plant_params(&plant.set_plant).map_err(anyhow::Error::msg)?,
        )?),
    }
}

/// Tunes with a progress bar on a terminal and plain lines otherwise; returns the wall time [s].
fn run_ga(
    rec: &Recording,
    base: &EstimatorParams,
    r: Reference,
    options: &TuneOptions,
) -> Result<(Tuning, f64), CalibrationError> {
    let total = options.ga.generations as u64;
    let bar = progress_bar(total, "generations");
    let progress = |g: &Generation| match &bar {
        Some(bar) => {
            bar.set_position(g.index as u64);
            bar.set_message(format!("best RMSE {:.3} N", g.best_objective));
        }
        None => eprintln!(
            "GA generation {}/{total}: best RMSE {:.6} N, {} evaluations",
            g.index, g.best_objective, g.evaluations
        ),
    };
    let start = Instant::now();
    let tuning = tune(rec, base, r, options, progress);
    let wall = start.elapsed().as_secs_f64();
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    Ok((tuning?, wall))
}

/// A progress bar on a terminal; `None` (plain lines instead) otherwise.
fn progress_bar(total: u64, unit: &str) -> Option<ProgressBar> {
    std::io::stderr().is_terminal().then(|| {
        let bar = ProgressBar::new(total);
        bar.set_style(
            ProgressStyle::with_template(&format!("GA {{bar:30}} {{pos}}/{{len}} {unit}, {{msg}}"))
                .expect("valid template"),
        );
        bar
    })
}

fn print_identification(id: &Identification) {
    let (s, f) = (&id.params.stiffness, &id.friction);
    println!(
        "Eq. (14): a3 = {:.6e}, a2 = {:.6e}, a1 = {:.6e}, a0 = {:.6}, contact angle = {:.4} rad (threshold {:.1} N); \
         output-error RMSE {:.3} N over {} samples in contact",
        s.a3, s.a2, s.a1, s.a0, s.contact_angle, id.stiffness.contact_threshold, id.stiffness.rmse, id.stiffness.samples
    );
    println!(
        "Eq. (9)-(10): friction half-band {:.6e} N m + {:.6e} N m/N * F from {} force bins (RMSE {:.3e} N m)",
        f.friction_torque,
        f.friction_load_coefficient,
        f.bins.len(),
        f.rmse
    );
}

fn print_tuning(t: &Tuning, wall: f64) {
    println!(
        "GA: Q = {:.6e}, R = {:.6e}, Q/R = {:.6e}, steady-state K = {:.6e}, RMSE {:.3} N; {} generations, {} evaluations, {:.3} s",
        t.params.process_noise,
        t.params.measurement_noise,
        t.ratio,
        t.steady_state_gain,
        t.rmse,
        t.ga.generations.len(),
        t.ga.evaluations,
        wall
    );
    let s = &t.scan;
    println!(
        "Q/R scan: optimum Q/R = {:.4e} with RMSE {:.3} N; the initial range allows {:.0e} to {:.0e}{}",
        s.best_ratio,
        s.best_rmse,
        s.reachable.0,
        s.reachable.1,
        if s.reachable_optimum { "" } else { " (optimum out of reach)" }
    );
}

/// The profiles `all` evaluates on, and whether the tuning saw them.
const EVALUATED: [(Profile, bool); 5] = [
    (Profile::Stepwise, false),
    (Profile::Ramp, false),
    (Profile::Abs, true),
    (Profile::Panic, true),
    (Profile::Random, true),
];

/// The window of the stepwise zoom plot: an apply to 7.5 kN, a release to 0.5 kN and an apply
/// to 9 kN [s].
const STEPWISE_ZOOM: (f64, f64) = (27.0, 30.0);

fn all(out_dir: &Path, options: &TuneOptions, set_plant: &[String]) -> anyhow::Result<()> {
    let start = Instant::now();
    let plant = plant_params(set_plant).map_err(anyhow::Error::msg)?;
    let base = EstimatorParams::DOCUMENTED;
    let ramp = record(Profile::Ramp, &plant, &base);
    let stepwise = record(Profile::Stepwise, &plant, &base);
    // Standstill speeds at the base bandwidth, then the other bandwidths.
    let total = ((STANDSTILL_SPEEDS.len() + BANDWIDTHS.len() - 1) * options.ga.generations) as u64;
    let bar = progress_bar(total, "candidates x GA generations");
    let calibration = calibrate(
        &stepwise,
        &ramp,
        &base,
        Reference::Sensor,
        options,
        (&STANDSTILL_SPEEDS, &BANDWIDTHS),
        |i, g| {
            if let Some(bar) = &bar {
                bar.set_position((i * options.ga.generations + g.index) as u64);
                bar.set_message(format!(
                    "candidate {}: best RMSE {:.3} N",
                    i + 1,
                    g.best_objective
                ));
            }
        },
    )?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    for c in &calibration.candidates {
        println!(
            "standstill speed {:6.0} rad/s, differentiator bandwidth {:6.0} rad/s: torque balance RMSE {:.3} N, GA-tuned filter RMSE {:.3} N",
            c.standstill_speed, c.bandwidth, c.torque_balance, c.tuned
        );
    }
    let (id, tuning, wall) = (
        &calibration.identification,
        &calibration.tuning,
        calibration.tuning_seconds,
    );
    println!(
        "chosen: standstill speed {} rad/s, bandwidth {} rad/s (least GA-tuned RMSE on {})",
        id.params.torque_balance.standstill_speed,
        id.params.differentiator_bandwidth,
        stepwise.origin()
    );
    print_identification(id);
    print_tuning(tuning, wall);
    let tuned = tuning.params;
    let method_options = TuneOptions::default();
    let (method, method_wall) = if *options == method_options {
        (tuning.clone(), wall)
    } else {
        println!("The method's exact GA settings (linear genes, every default), for the report:");
        let (t, w) = run_ga(&stepwise, &id.params, Reference::Sensor, &method_options)?;
        print_tuning(&t, w);
        (t, w)
    };

    // Fresh recordings with the tuned estimator listening, as the co-simulation of the FMUs.
    let recordings: Vec<(Recording, bool)> = EVALUATED
        .iter()
        .map(|&(profile, held_out)| (record(profile, &plant, &tuned), held_out))
        .collect();
    let mut rows = Vec::new();
    let mut traces: Vec<(String, Traces)> = Vec::new();
    for (rec, held_out) in &recordings {
        let (row, t) = report::evaluate(rec, &tuned, Some(&method.params), *held_out)?;
        traces.push((rec.origin().trim_start_matches("bench:").to_owned(), t));
        rows.push(row);
    }
    let report = Report {
        plant: Some(set_plant.to_vec()),
        tuned,
        untuned: report::untuned(&tuned),
        rows,
        tuning: Some(TuningSummary::new(
            tuning,
            &stepwise,
            Reference::Sensor,
            wall,
        )),
        method_tuning: Some(TuningSummary::new(
            &method,
            &stepwise,
            Reference::Sensor,
            method_wall,
        )),
        candidates: Some(calibration.candidates.clone()),
    };

    std::fs::create_dir_all(out_dir).map_err(|e| CalibrationError::io(out_dir, e))?;
    for (name, t) in &traces {
        report::plot(&out_dir.join(format!("{name}.png")), t, None)?;
        if name == Profile::Stepwise.name() {
            report::plot(
                &out_dir.join(format!("{name}-zoom.png")),
                t,
                Some(STEPWISE_ZOOM),
            )?;
        }
    }
    report.write(&out_dir.join("report.md"), &out_dir.join("report.json"))?;
    write_params(&out_dir.join("params.json"), &tuned)?;
    print!("{}", report.markdown());
    println!(
        "wrote {} in {:.1} s",
        out_dir.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn bench(runs: usize, options: &TuneOptions, plant: &PlantParams) -> Result<(), CalibrationError> {
    let base = EstimatorParams::DOCUMENTED;
    let stepwise = record(Profile::Stepwise, plant, &base);
    let id = identify(
        &stepwise,
        &record(Profile::Ramp, plant, &base),
        &base,
        Reference::Sensor,
    )?;
    println!(
        "{} samples, {} threads",
        stepwise.len(),
        rayon::current_num_threads()
    );
    for run in 1..=runs {
        let start = Instant::now();
        let models = calibration::tune::ModelOutputs::new(&stepwise, &id.params);
        let models_time = start.elapsed().as_secs_f64();
        let t = Instant::now();
        let result = calibration::tune::run_ga(
            &models,
            &stepwise,
            &id.params,
            Reference::Sensor,
            options,
            |_| {},
        )?;
        let ga = t.elapsed().as_secs_f64();
        println!(
            "run {run}: models {:.1} ms, GA {:.1} ms for {} evaluations ({:.0} evaluations/s, {:.2} ns/sample), RMSE {:.3} N",
            1e3 * models_time,
            1e3 * ga,
            result.evaluations,
            result.evaluations as f64 / ga,
            1e9 * ga / (result.evaluations * stepwise.len()) as f64,
            result.best_objective
        );
    }
    Ok(())
}
