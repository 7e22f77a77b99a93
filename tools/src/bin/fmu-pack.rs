//! Packages the FMUs and checks packaged ones: `fmu-pack pack` and `fmu-pack check`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use fmu_package::{check_fmu, write_fmu, Platform, UnknownPlatform};

#[derive(Parser)]
#[command(about = "Package and check the project's FMI 2.0 Co-Simulation FMUs")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Which {
    Estimator,
    Plant,
}

#[derive(Subcommand)]
enum Command {
    /// Write an .fmu from the model's variable table and its built shared libraries.
    Pack {
        #[arg(long, value_enum)]
        model: Which,
        /// PLATFORM=PATH: the cdylib cargo built for PLATFORM (linux64: lib<crate>.so, win64:
        /// <crate>.dll), stored as binaries/PLATFORM/<modelIdentifier>.<so|dll>; repeatable, one
        /// per platform. A bare PATH means linux64.
        #[arg(long, required = true, value_name = "PLATFORM=PATH", value_parser = library)]
        library: Vec<(Platform, PathBuf)>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Check that an .fmu has the expected entries and that its XML matches this build's code.
    Check {
        #[arg(long, value_enum)]
        model: Which,
        fmu: PathBuf,
    },
}

/// `PLATFORM=PATH`, or a bare `PATH` for linux64 (the form before there were platforms).
fn library(arg: &str) -> Result<(Platform, PathBuf), UnknownPlatform> {
    match arg.split_once('=') {
        Some((platform, path)) if !platform.contains('/') => {
            Ok((platform.parse::<Platform>()?, PathBuf::from(path)))
        }
        _ => Ok((Platform::Linux64, PathBuf::from(arg))),
    }
}

fn libraries(l: &[(Platform, PathBuf)]) -> Vec<(Platform, &Path)> {
    l.iter().map(|(p, path)| (*p, path.as_path())).collect()
}

fn run(command: Command) -> anyhow::Result<()> {
    use estimator_fmu::{EstimatorFmu, EQUATIONS_HTML as ESTIMATOR};
    use plant_fmu::{PlantFmu, EQUATIONS_HTML as PLANT};
    match command {
        Command::Pack {
            model: Which::Estimator,
            library,
            out,
        } => write_fmu::<EstimatorFmu>(&libraries(&library), &out, ESTIMATOR)?,
        Command::Pack {
            model: Which::Plant,
            library,
            out,
        } => write_fmu::<PlantFmu>(&libraries(&library), &out, PLANT)?,
        Command::Check {
            model: Which::Estimator,
            fmu,
        } => _ = check_fmu::<EstimatorFmu>(&fmu)?,
        Command::Check {
            model: Which::Plant,
            fmu,
        } => _ = check_fmu::<PlantFmu>(&fmu)?,
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse().command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmu-pack: {e:#}");
            ExitCode::FAILURE
        }
    }
}
