//! Bench helpers for the FMU test suite: the braking profiles as CSV, the native co-simulation
//! of plant and estimator (the reference of the bit-exact comparison with the fmpy harness), and
//! the estimator library run offline over a recording (the reference of the bit-exact estimator
//! FMU comparison).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand};
use calibration::virtual_bench;
use emb_force::estimator::VirtualSensor;
use plant_fmu::plant_params;
use plant::profiles::SAMPLE_INTERVAL;
use plant::Profile;

#[derive(Parser)]
#[command(
    about = "Braking profiles, native co-simulations and offline estimator runs as CSV (numbers in shortest round-trip form)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Write `time,force_demand` of a profile at t = k * 0.2 ms.
    Profile {
        /// stepwise, ramp, abs, panic or random.
        name: Profile,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Co-simulate a profile natively: the plant in closed loop on its force sensor, the
    /// estimator with the FMU's start values listening, in the order of tests/cosim.py (the
    /// same numbers, bit for bit). Writes every recording column as CSV.
    Record {
        /// stepwise, ramp, abs, panic or random.
        name: Profile,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// A plant FMU parameter (name as in EmbPlant's modelDescription.xml); repeatable.
        #[arg(long = "set-plant", value_name = "NAME=VALUE")]
        set_plant: Vec<String>,
    },
    /// Run the estimator with the FMU's start values once per row of the `motor_angle` and
    /// `motor_current_q` columns; write time, the 6 real outputs and estimator_status.
    Estimate {
        input: PathBuf,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

const ESTIMATE_HEADER: &str =
    "time,clamp_force,clamp_force_stiffness,clamp_force_torque,kalman_gain,error_covariance,innovation,estimator_status";

fn profile(name: Profile, out: &mut dyn Write) -> Result<(), String> {
    writeln!(out, "time,force_demand").map_err(|e| e.to_string())?;
    for k in 0..name.sample_count() {
        let t = k as f64 * SAMPLE_INTERVAL;
        writeln!(out, "{t:?},{:?}", name.demand(t)).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn record(name: Profile, out: &Path, set_plant: &[String]) -> Result<(), String> {
    let plant = plant_params(set_plant)?;
    let start = Instant::now();
    let recording = virtual_bench::record(name, &plant, &estimator_fmu::baked_params());
    let simulated = start.elapsed();
    recording.write(out).map_err(|e| e.to_string())?;
    eprintln!(
        "{name}: {} samples, co-simulated in {:.3} s, written in {:.3} s",
        recording.len(),
        simulated.as_secs_f64(),
        (start.elapsed() - simulated).as_secs_f64()
    );
    Ok(())
}

/// Reads its input with its own parser, not `Recording::read`: the estimator FMU's bit-exact
/// test feeds NaN and infinite samples (to check how they are rejected), and a recording
/// refuses non-finite values by design.
fn estimate(input: &Path, out: &mut dyn Write) -> Result<(), String> {
    let origin = input.display();
    let mut reader = csv::Reader::from_path(input).map_err(|e| format!("{origin}: {e}"))?;
    let headers = reader
        .headers()
        .map_err(|e| format!("{origin}: {e}"))?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("{origin}: no column '{name}'"))
    };
    let columns = [
        column("time")?,
        column("motor_angle")?,
        column("motor_current_q")?,
    ];
    let p = estimator_fmu::baked_params();
    let mut sensor = VirtualSensor::new(&p);
    writeln!(out, "{ESTIMATE_HEADER}").map_err(|e| e.to_string())?;
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("{origin}: {e}"))?;
        let [t, angle, current] = columns.map(|c| record[c].trim().parse::<f64>());
        let (Ok(t), Ok(angle), Ok(current)) = (t, angle, current) else {
            return Err(format!("{origin}: data row {}: not a number", row + 1));
        };
        let e = sensor.update(&p, angle, current);
        let values: Vec<String> = e.reals().iter().map(|v| format!("{v:?}")).collect();
        writeln!(out, "{t:?},{},{}", values.join(","), e.status as i32)
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// A buffered writer on `path`, or on standard output.
fn output(path: Option<PathBuf>) -> Result<BufWriter<Box<dyn Write>>, String> {
    Ok(BufWriter::new(match path {
        Some(path) => {
            Box::new(File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?)
        }
        None => Box::new(io::stdout().lock()),
    }))
}

fn run(command: Command) -> Result<(), String> {
    let mut out = match command {
        Command::Record {
            name,
            out,
            set_plant,
        } => return record(name, &out, &set_plant),
        Command::Profile { name, out } => {
            let mut w = output(out)?;
            profile(name, &mut w)?;
            w
        }
        Command::Estimate { input, out } => {
            let mut w = output(out)?;
            estimate(&input, &mut w)?;
            w
        }
    };
    out.flush().map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    match run(Cli::parse().command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("virtual-bench: {e}");
            ExitCode::FAILURE
        }
    }
}
