//! Packages the FMUs and checks packaged ones: `fmu-pack pack` and `fmu-pack check`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use fmu_package::{check_fmu, write_fmu};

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
    /// Write an .fmu from the model's variable table and its built shared library.
    Pack {
        #[arg(long, value_enum)]
        model: Which,
        /// The cdylib built by cargo (lib<crate>.so); it is stored as <modelIdentifier>.so.
        #[arg(long)]
        library: PathBuf,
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

fn main() -> ExitCode {
    use estimator_fmu::{EstimatorFmu, EQUATIONS_HTML as ESTIMATOR};
    use plant_fmu::{PlantFmu, EQUATIONS_HTML as PLANT};
    let result = match Cli::parse().command {
        Command::Pack {
            model: Which::Estimator,
            library,
            out,
        } => write_fmu::<EstimatorFmu>(&library, &out, ESTIMATOR),
        Command::Pack {
            model: Which::Plant,
            library,
            out,
        } => write_fmu::<PlantFmu>(&library, &out, PLANT),
        Command::Check {
            model: Which::Estimator,
            fmu,
        } => check_fmu::<EstimatorFmu>(&fmu),
        Command::Check {
            model: Which::Plant,
            fmu,
        } => check_fmu::<PlantFmu>(&fmu),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmu-pack: {e}");
            ExitCode::FAILURE
        }
    }
}
