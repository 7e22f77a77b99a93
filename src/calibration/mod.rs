//! Calibration of the virtual sensor from bench recordings, in three steps:
//!
//! 1. [`identify`]: the constants of the dynamic stiffness model, Eq. (14), and its contact
//!    angle from a dynamic recording; the friction half-band of the torque balance model,
//!    Eq. (9)-(10), from a slow apply/release `ramp` recording.
//! 2. [`tune`]: Q and R of the Kalman filter, Eq. (17)-(18), by the method's real-coded GA,
//!    minimising the RMSE of the fused estimate against the reference force.
//! 3. [`report`]: the method's table (RMSE of each model and of the untuned and tuned filter
//!    against the exact force, and the improvement) as Markdown, JSON and plots.
//!
//! Every step runs the very [`VirtualSensor`](crate::estimator::VirtualSensor) code of the FMU
//! over the recorded encoder angle and q-axis current, one update per sample; the GA's
//! objective runs the sensor's models once and then only its filter step,
//! [`fuse`](crate::estimator::fuse), per evaluation.

pub mod identify;
pub mod report;
pub mod tune;

use std::fmt;
use std::path::Path;

use crate::estimator::EstimatorParams;
use crate::ga::GaError;
use crate::recording::{Column, Recording, RecordingError};

/// The force a calibration fits to.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Reference {
    /// The bench's force sensor, `clamp_force_sensor` (what a real bench has).
    #[default]
    Sensor,
    /// The plant's exact force, `clamp_force` (only a virtual bench has it).
    Exact,
}

impl Reference {
    /// The recording column holding this reference.
    pub fn column(self) -> Column {
        match self {
            Reference::Sensor => Column::ClampForceSensor,
            Reference::Exact => Column::ClampForce,
        }
    }
}

/// Why a calibration step failed.
#[derive(Clone, Debug, PartialEq)]
pub enum CalibrationError {
    /// A recording could not be read or lacks a column.
    Recording(RecordingError),
    /// The GA settings are invalid.
    Ga(GaError),
    /// The data do not allow the step; `origin` names the recording or file.
    Data { origin: String, message: String },
    /// A file could not be read or written.
    Io { path: String, message: String },
}

impl CalibrationError {
    pub(crate) fn data(origin: &str, message: impl Into<String>) -> Self {
        CalibrationError::Data {
            origin: origin.to_owned(),
            message: message.into(),
        }
    }

    pub fn io(path: &Path, error: impl fmt::Display) -> Self {
        CalibrationError::Io {
            path: path.display().to_string(),
            message: error.to_string(),
        }
    }
}

impl fmt::Display for CalibrationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Recording(e) => e.fmt(f),
            Self::Ga(e) => e.fmt(f),
            Self::Data { origin, message } => write!(f, "{origin}: {message}"),
            Self::Io { path, message } => write!(f, "{path}: {message}"),
        }
    }
}

impl std::error::Error for CalibrationError {}

impl From<RecordingError> for CalibrationError {
    fn from(e: RecordingError) -> Self {
        CalibrationError::Recording(e)
    }
}

impl From<GaError> for CalibrationError {
    fn from(e: GaError) -> Self {
        CalibrationError::Ga(e)
    }
}

/// Root mean square of `a - b` (NaN for empty slices).
pub fn rmse(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>() / a.len().min(b.len()) as f64)
        .sqrt()
}

/// Checks that a recording is sampled at the estimator's period: Eq. (14) and the
/// differentiator of Eq. (8) are discrete-time, their constants hold for one sample period.
///
/// # Errors
/// [`CalibrationError::Data`] naming the first data row whose interval differs by more than
/// 0.1 %.
pub fn check_sample_period(rec: &Recording, p: &EstimatorParams) -> Result<(), CalibrationError> {
    let ts = p.sample_period;
    match rec.time().windows(2).position(|w| ((w[1] - w[0]) - ts).abs() > 1e-3 * ts) {
        Some(k) => Err(CalibrationError::data(
            rec.origin(),
            format!(
                "data row {}, column 'time': interval {:?} s differs from the estimator's sample_period {ts:?} s",
                k + 2,
                rec.time()[k + 1] - rec.time()[k]
            ),
        )),
        None => Ok(()),
    }
}

/// Reads a parameter file (the JSON of [`EstimatorParams`]) and validates it.
///
/// # Errors
/// [`CalibrationError::Io`] naming the file for a read, parse or validation failure.
pub fn read_params(path: &Path) -> Result<EstimatorParams, CalibrationError> {
    let text = std::fs::read_to_string(path).map_err(|e| CalibrationError::io(path, e))?;
    let params: EstimatorParams =
        serde_json::from_str(&text).map_err(|e| CalibrationError::io(path, e))?;
    params
        .validate()
        .map_err(|e| CalibrationError::io(path, e))?;
    Ok(params)
}

/// Writes a parameter file atomically, as pretty JSON with round-trip exact numbers.
///
/// # Errors
/// [`CalibrationError::Io`] naming the file.
pub fn write_params(path: &Path, params: &EstimatorParams) -> Result<(), CalibrationError> {
    write_json(path, params)
}

/// Writes any serialisable value atomically as pretty JSON.
pub(crate) fn write_json<T: serde::Serialize>(
    path: &Path,
    value: &T,
) -> Result<(), CalibrationError> {
    crate::recording::write_atomic(path, |out| {
        serde_json::to_writer_pretty(&mut *out, value).map_err(std::io::Error::other)?;
        std::io::Write::write_all(out, b"\n")
    })
    .map_err(|e| CalibrationError::io(path, e))
}
