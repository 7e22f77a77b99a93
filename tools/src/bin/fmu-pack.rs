//! Packages the FMUs and checks packaged ones: `fmu-pack pack` and `fmu-pack check`. Packaging
//! needs no compiler: the estimator's parameters go into `resources/parameters.json` and the
//! XML's start values, the libraries are those of the last build.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand, ValueEnum};
use estimator_fmu::{parameters, EstimatorFmu, PARAMETERS_FILE};
use fmu_package::{built_libraries, check_fmu, write_fmu, PackageError, Platform, UnknownPlatform};
use plant_fmu::PlantFmu;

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
    /// Write an .fmu from the model's variable table, its built shared libraries and (the
    /// estimator) a parameter file.
    Pack {
        #[arg(long, value_enum)]
        model: Which,
        /// The estimator's parameter file (a flat JSON object of its parameter names to
        /// numbers, e.g. target/fmu/report/params.json; `{}` for the documented defaults):
        /// packaged as resources/parameters.json and as the XML's start values. Required for
        /// the estimator, refused for the plant.
        #[arg(long, value_name = "FILE")]
        params: Option<PathBuf>,
        /// PLATFORM=PATH: the cdylib cargo built for PLATFORM (linux64: lib<crate>.so, win64:
        /// <crate>.dll), stored as binaries/PLATFORM/<modelIdentifier>.<so|dll>; repeatable, one
        /// per platform. A bare PATH means linux64. Default: every platform found in the last
        /// build, target/x86_64-unknown-linux-gnu/release/ (else target/release/) for linux64
        /// and target/x86_64-pc-windows-gnu/release/ for win64.
        #[arg(long, value_name = "PLATFORM=PATH", value_parser = library)]
        library: Vec<(Platform, PathBuf)>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Check that an .fmu has the expected entries, that the model accepts its resources and
    /// that its XML (start values included) matches them and this build's variable table.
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

/// The libraries of one model's last build under a target directory ([`built_libraries`]).
type LastBuild = fn(&Path) -> Result<Vec<(Platform, PathBuf)>, PackageError>;

/// The libraries given, or else every platform's library of the last build in the target
/// directory of this program (`target/<profile>/fmu-pack`).
fn libraries(
    given: Vec<(Platform, PathBuf)>,
    last_build: LastBuild,
) -> anyhow::Result<Vec<(Platform, PathBuf)>> {
    if !given.is_empty() {
        return Ok(given);
    }
    let exe = std::env::current_exe().context("the path of fmu-pack")?;
    let target = exe
        .parent()
        .and_then(Path::parent)
        .context("fmu-pack is not in a cargo target directory; give --library PLATFORM=PATH")?;
    let found = last_build(target)?;
    let modified = |path: &Path| std::fs::metadata(path).and_then(|m| m.modified()).ok();
    for (p, l) in &found {
        eprintln!("fmu-pack: {p}: {}", l.display());
        if modified(l) < modified(&exe) {
            eprintln!("fmu-pack: warning: {} is older than fmu-pack: rebuild it (./build-fmu) if the code changed since", l.display());
        }
    }
    Ok(found)
}

fn as_paths(l: &[(Platform, PathBuf)]) -> Vec<(Platform, &Path)> {
    l.iter().map(|(p, path)| (*p, path.as_path())).collect()
}

fn run(command: Command) -> anyhow::Result<()> {
    use estimator_fmu::EQUATIONS_HTML as ESTIMATOR;
    use plant_fmu::EQUATIONS_HTML as PLANT;
    match command {
        Command::Pack {
            model: Which::Estimator,
            params,
            library,
            out,
        } => {
            let Some(params) = params else {
                bail!("--model estimator needs --params FILE, the parameter file to package (e.g. target/fmu/report/params.json; a file holding {{}} gives the documented defaults)");
            };
            let p = parameters::read(&params)?;
            let json = parameters::to_json(&p);
            let libraries = libraries(library, built_libraries::<EstimatorFmu>)?;
            write_fmu(
                &EstimatorFmu::new(&p),
                &as_paths(&libraries),
                &[(PARAMETERS_FILE, json.as_bytes())],
                &out,
                ESTIMATOR,
            )?;
        }
        Command::Pack {
            model: Which::Plant,
            params,
            library,
            out,
        } => {
            if let Some(params) = params {
                bail!(
                    "--params {}: the plant FMU has no parameter file (--params is for --model estimator)",
                    params.display()
                );
            }
            let libraries = libraries(library, built_libraries::<PlantFmu>)?;
            write_fmu(
                &PlantFmu::default(),
                &as_paths(&libraries),
                &[],
                &out,
                PLANT,
            )?;
        }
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
