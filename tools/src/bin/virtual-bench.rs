//! Virtual bench helpers for the FMU test suite: the braking profiles as CSV, the native co-simulation
//! of plant and estimator (the reference of the bit-exact comparison with the fmpy harness), and
//! the estimator library run offline over a recording (the reference of the bit-exact estimator
//! FMU comparison).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{anyhow, Context};
use calibration::recording::Column;
use calibration::virtual_bench;
use clap::{Parser, Subcommand};
use emb_force::estimator::{EstimatorParams, Output, VirtualSensor};
use estimator_fmu::parameters;
use plant::profiles::SAMPLE_INTERVAL;
use plant::Profile;
use plant_fmu::plant_params;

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
    /// Write `time,force_demand` of a profile at t = k * 0.2 ms, and `vehicle_speed` for the
    /// profiles that drive (city, downhill).
    Profile {
        /// stepwise, ramp, abs, panic, random, city or downhill.
        name: Profile,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Co-simulate a profile natively: the plant in closed loop on its force sensor, the
    /// estimator with the parameters of --params listening, in the order of harness/cosim.py
    /// (the same numbers, bit for bit, as an estimator FMU packaged with them). Writes every
    /// recording column as CSV.
    Record {
        /// stepwise, ramp, abs, panic, random, city or downhill.
        name: Profile,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// A plant FMU parameter (name as in EmbPlant's modelDescription.xml), or @PRESET
        /// (default, method-like, hot, worn: plant/presets/) or @FILE (a JSON object of them);
        /// repeatable, later ones override.
        #[arg(long = "set-plant", value_name = "NAME=VALUE|@PRESET|@FILE")]
        set_plant: Vec<String>,
        /// The estimator's parameter file, as packaged into its FMU (default: the documented
        /// defaults).
        #[arg(long, value_name = "FILE")]
        params: Option<PathBuf>,
    },
    /// A long bench log for timing the calibration: the ramp, stepwise, abs, panic and random
    /// recordings of the virtual bench (documented estimator) repeated in that order, cut at
    /// --samples rows, with one continuous time column t = k * 0.2 ms. Writes the columns of
    /// a bench log (time, force_demand, motor_angle, motor_current_q, motor_speed, clamp_force,
    /// clamp_force_sensor) as CSV.
    LongLog {
        /// Rows to write (3,000,000: ten minutes at 5 kHz).
        #[arg(long, default_value_t = 3_000_000)]
        samples: usize,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the estimator with the parameters of --params once per row of the `motor_angle` and
    /// `motor_current_q` columns; write time and the estimator's outputs, named as the FMU's
    /// (the 6 real outputs and estimator_status).
    Estimate {
        input: PathBuf,
        /// Output file (default: standard output).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The estimator's parameter file, as packaged into its FMU (default: the documented
        /// defaults).
        #[arg(long, value_name = "FILE")]
        params: Option<PathBuf>,
    },
}

fn profile(name: Profile, out: &mut dyn Write) -> io::Result<()> {
    let drives =
        (0..name.sample_count()).any(|k| name.vehicle_speed(k as f64 * SAMPLE_INTERVAL) > 0.0);
    let speed_column = if drives { ",vehicle_speed" } else { "" };
    writeln!(out, "time,force_demand{speed_column}")?;
    for k in 0..name.sample_count() {
        let t = k as f64 * SAMPLE_INTERVAL;
        write!(out, "{t:?},{:?}", name.demand(t))?;
        if drives {
            write!(out, ",{:?}", name.vehicle_speed(t))?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// The profiles a long log repeats, in order.
const LONG_LOG_PROFILES: [Profile; 5] = [
    Profile::Ramp,
    Profile::Stepwise,
    Profile::Abs,
    Profile::Panic,
    Profile::Random,
];

fn long_log(samples: usize, out: &mut dyn Write) -> anyhow::Result<()> {
    let plant = plant_params(&[""; 0]).map_err(anyhow::Error::msg)?;
    let recordings: Vec<_> = LONG_LOG_PROFILES
        .iter()
        .map(|&profile| virtual_bench::record(profile, &plant, &EstimatorParams::DOCUMENTED))
        .collect();
    let columns: Vec<Vec<&[f64]>> = recordings
        .iter()
        .map(|rec| {
            Column::LOG[1..]
                .iter()
                .map(|&c| rec.require(c))
                .collect::<Result<_, _>>()
        })
        .collect::<Result<_, _>>()?;
    let names: Vec<&str> = Column::LOG.iter().map(|c| c.name()).collect();
    writeln!(out, "{}", names.join(","))?;
    let rows = columns
        .iter()
        .cycle()
        .flat_map(|cols| (0..cols[0].len()).map(move |k| (cols, k)));
    for (row, (cols, k)) in rows.take(samples).enumerate() {
        write!(out, "{:?}", row as f64 * SAMPLE_INTERVAL)?;
        for column in cols {
            write!(out, ",{:?}", column[k])?;
        }
        writeln!(out)?;
    }
    Ok(())
}

/// The parameters of the file `path`, or the documented defaults.
fn estimator_params(path: Option<&Path>) -> anyhow::Result<EstimatorParams> {
    Ok(match path {
        Some(path) => parameters::read(path)?,
        None => EstimatorParams::DOCUMENTED,
    })
}

fn record(
    name: Profile,
    out: &Path,
    set_plant: &[String],
    p: &EstimatorParams,
) -> anyhow::Result<()> {
    let plant = plant_params(set_plant).map_err(anyhow::Error::msg)?;
    let start = Instant::now();
    let recording = virtual_bench::record(name, &plant, p);
    let simulated = start.elapsed();
    recording.write(out)?;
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
fn estimate(input: &Path, p: &EstimatorParams, out: &mut dyn Write) -> anyhow::Result<()> {
    let origin = input.display();
    let mut reader = csv::Reader::from_path(input).with_context(|| origin.to_string())?;
    let headers = reader
        .headers()
        .with_context(|| origin.to_string())?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow!("{origin}: no column '{name}'"))
    };
    let columns = [
        column("time")?,
        column("motor_angle")?,
        column("motor_current_q")?,
    ];
    let mut sensor = VirtualSensor::new(p);
    let header: Vec<&str> = std::iter::once("time")
        .chain(Output::ALL.map(Output::name))
        .collect();
    writeln!(out, "{}", header.join(","))?;
    for (row, record) in reader.records().enumerate() {
        let record = record.with_context(|| origin.to_string())?;
        let [t, angle, current] = columns.map(|c| record[c].trim().parse::<f64>());
        let (Ok(t), Ok(angle), Ok(current)) = (t, angle, current) else {
            return Err(anyhow!("{origin}: data row {}: not a number", row + 1));
        };
        let e = sensor.update(p, angle, current);
        write!(out, "{t:?}")?;
        for output in Output::REALS {
            write!(out, ",{:?}", output.of(e))?;
        }
        writeln!(out, ",{}", e.status as i32)?;
    }
    Ok(())
}

/// A buffered writer on `path`, or on standard output.
fn output(path: Option<PathBuf>) -> anyhow::Result<BufWriter<Box<dyn Write>>> {
    Ok(BufWriter::new(match path {
        Some(path) => Box::new(File::create(&path).with_context(|| path.display().to_string())?),
        None => Box::new(io::stdout().lock()),
    }))
}

fn run(command: Command) -> anyhow::Result<()> {
    let mut out = match command {
        Command::Record {
            name,
            out,
            set_plant,
            params,
        } => {
            return record(
                name,
                &out,
                &set_plant,
                &estimator_params(params.as_deref())?,
            )
        }
        Command::Profile { name, out } => {
            let mut w = output(out)?;
            profile(name, &mut w)?;
            w
        }
        Command::LongLog { samples, out } => {
            let mut w = output(out)?;
            long_log(samples, &mut w)?;
            w
        }
        Command::Estimate { input, out, params } => {
            let p = estimator_params(params.as_deref())?;
            let mut w = output(out)?;
            estimate(&input, &p, &mut w)?;
            w
        }
    };
    Ok(out.flush()?)
}

fn main() -> ExitCode {
    match run(Cli::parse().command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("virtual-bench: {e:#}");
            ExitCode::FAILURE
        }
    }
}
