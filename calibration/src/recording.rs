//! Test-rig recordings (of a real rig or the virtual bench): one column of `f64` per signal,
//! sampled at the rig's 0.2 ms interval,
//! stored as CSV with a header row of the column names below.
//!
//! Reading validates every value it keeps and refuses a file with a clear error naming the file,
//! the 1-based data row and the column; columns the reader does not know are ignored. Writing
//! goes to a temporary file next to the target and is renamed into place, so a partial output
//! file never exists. Numbers are written in Rust's shortest round-trip form, so a CSV round trip
//! gives back the very same bits.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use emb_force::estimator::Output;

/// The signals a recording may hold, in the order they are written.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Column {
    /// Sample time [s].
    Time,
    /// Clamp-force demand of the braking profile [N].
    ForceDemand,
    /// Encoder angle of the motor [rad].
    MotorAngle,
    /// Measured q-axis current [A].
    MotorCurrentQ,
    /// Motor speed [rad/s].
    MotorSpeed,
    /// Exact clamp force of the plant [N] (the ground truth of evaluation).
    ClampForce,
    /// Force-sensor reading [N] (the reference of calibration on a real test rig).
    ClampForceSensor,
    /// Fused estimate x(k|k), Eq. (16) [N].
    ClampForceEstimate,
    /// Dynamic stiffness model alone, Eq. (14) [N].
    ClampForceStiffness,
    /// Torque balance model alone, Eq. (8)-(10) [N].
    ClampForceTorque,
    /// Kalman gain K(k), Eq. (17).
    KalmanGain,
    /// Error covariance P(k|k), Eq. (19) [N^2].
    ErrorCovariance,
    /// Innovation z(k) - x(k|k-1) [N].
    Innovation,
    /// Estimator status code (0 = sample used).
    EstimatorStatus,
}

impl Column {
    /// Number of known columns.
    pub const COUNT: usize = 14;

    /// Every column, in file order.
    pub const ALL: [Column; Column::COUNT] = [
        Column::Time,
        Column::ForceDemand,
        Column::MotorAngle,
        Column::MotorCurrentQ,
        Column::MotorSpeed,
        Column::ClampForce,
        Column::ClampForceSensor,
        Column::ClampForceEstimate,
        Column::ClampForceStiffness,
        Column::ClampForceTorque,
        Column::KalmanGain,
        Column::ErrorCovariance,
        Column::Innovation,
        Column::EstimatorStatus,
    ];

    /// Columns every recording holds: what the estimator needs.
    pub const ALWAYS: [Column; 3] = [Column::Time, Column::MotorAngle, Column::MotorCurrentQ];

    /// The header name of the column. The estimator's columns are named after its FMU outputs
    /// ([`Output::name`]), except the fused estimate (see [`Column::output`]).
    pub const fn name(self) -> &'static str {
        match self.output() {
            Some(Output::ClampForce) => "clamp_force_estimate",
            Some(output) => output.name(),
            None => match self {
                Column::Time => "time",
                Column::ForceDemand => "force_demand",
                Column::MotorAngle => "motor_angle",
                Column::MotorCurrentQ => "motor_current_q",
                Column::MotorSpeed => "motor_speed",
                Column::ClampForce => "clamp_force",
                Column::ClampForceSensor => "clamp_force_sensor",
                // The estimator's columns are named by their output, above.
                _ => unreachable!(),
            },
        }
    }

    /// The estimator output a column records, `None` for the plant's columns. The one place
    /// where recording and FMU differ: a recording holds the plant's exact force and the
    /// estimate side by side, so the estimator's `clamp_force` output is recorded as
    /// `clamp_force_estimate` ([`Column::ClampForceEstimate`]), while `clamp_force`
    /// ([`Column::ClampForce`]) is the plant's. Every other estimator column bears its
    /// output's name.
    pub const fn output(self) -> Option<Output> {
        Some(match self {
            Column::ClampForceEstimate => Output::ClampForce,
            Column::ClampForceStiffness => Output::ClampForceStiffness,
            Column::ClampForceTorque => Output::ClampForceTorque,
            Column::KalmanGain => Output::KalmanGain,
            Column::ErrorCovariance => Output::ErrorCovariance,
            Column::Innovation => Output::Innovation,
            Column::EstimatorStatus => Output::EstimatorStatus,
            _ => return None,
        })
    }

    /// The column recording the estimator output `output` (the inverse of [`Column::output`]).
    pub fn of_output(output: Output) -> Column {
        Column::ALL
            .into_iter()
            .find(|c| c.output() == Some(output))
            .expect("every estimator output has a column")
    }

    fn from_name(name: &str) -> Option<Column> {
        Column::ALL.into_iter().find(|c| c.name() == name)
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Column {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a recording was refused. Every variant names where the data came from (`origin`: the
/// file, or the in-memory source); row numbers count data rows from 1, after the header. The
/// I/O and CSV errors behind a refusal are its [`source`](std::error::Error::source), not part
/// of its message: print the chain (`{:#}` of `anyhow`) to see them.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be opened, read or written.
    #[error("{origin}")]
    Io {
        origin: String,
        #[source]
        source: io::Error,
    },
    /// The CSV structure is broken (for example a row with the wrong number of fields).
    #[error("{origin}: {}malformed CSV", row.map(|r| format!("data row {r}: ")).unwrap_or_default())]
    Csv {
        origin: String,
        row: Option<usize>,
        #[source]
        source: csv::Error,
    },
    /// A column the caller needs is not in the header.
    #[error("{origin}: required column '{column}' is missing from the header")]
    MissingColumn {
        origin: String,
        column: &'static str,
    },
    /// A known column appears twice in the header.
    #[error("{origin}: column '{column}' appears more than once in the header")]
    DuplicateColumn {
        origin: String,
        column: &'static str,
    },
    /// A value is not a number, or is NaN or infinite.
    #[error(
        "{origin}: data row {row}, column '{column}': '{text}': {}",
        bad_value_reason(text)
    )]
    BadValue {
        origin: String,
        row: usize,
        column: &'static str,
        text: String,
    },
    /// Time does not increase strictly from one row to the next.
    #[error(
        "{origin}: data row {row}, column 'time': {value:?} {} the previous row's {previous:?}; \
         time must increase strictly",
        if value == previous { "duplicates" } else { "is before" }
    )]
    Time {
        origin: String,
        row: usize,
        previous: f64,
        value: f64,
    },
    /// A column has another length than the time column (in-memory recordings only).
    #[error("{origin}: column '{column}' has {len} samples, the time column {expected}")]
    Length {
        origin: String,
        column: &'static str,
        len: usize,
        expected: usize,
    },
    /// Fewer samples than [`Recording::MIN_SAMPLES`].
    #[error("{origin}: {samples} data rows, at least {min} are needed")]
    TooFewSamples {
        origin: String,
        samples: usize,
        min: usize,
    },
}

/// Why the text of a [`RecordingError::BadValue`] was refused.
fn bad_value_reason(text: &str) -> &'static str {
    match text.parse::<f64>() {
        Ok(v) if v.is_nan() => "NaN is not allowed",
        Ok(_) => "an infinite value is not allowed",
        Err(_) => "not a number",
    }
}

/// A validated recording: equally long, finite columns with strictly increasing time and at
/// least [`Recording::MIN_SAMPLES`] rows. `time`, `motor_angle` and `motor_current_q` are always
/// present; every other column is optional.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    origin: String,
    columns: [Option<Vec<f64>>; Column::COUNT],
}

impl Recording {
    /// Fewest samples a recording may hold (20 ms at the rig's 0.2 ms interval).
    pub const MIN_SAMPLES: usize = 100;

    /// Builds a recording from in-memory columns; `origin` names the source in errors.
    ///
    /// # Errors
    /// A missing [`Column::ALWAYS`] column, columns of unequal length, a non-finite value,
    /// time not strictly increasing, or too few samples.
    pub fn new(
        origin: impl Into<String>,
        columns: impl IntoIterator<Item = (Column, Vec<f64>)>,
    ) -> Result<Self, RecordingError> {
        let origin = origin.into();
        let mut slots: [Option<Vec<f64>>; Column::COUNT] = Default::default();
        for (column, values) in columns {
            if slots[column.index()].replace(values).is_some() {
                return Err(RecordingError::DuplicateColumn {
                    origin,
                    column: column.name(),
                });
            }
        }
        let recording = Recording {
            origin,
            columns: slots,
        };
        recording.validate()?;
        Ok(recording)
    }

    /// Reads and validates a CSV recording. [`Column::ALWAYS`] and `required` must be in the
    /// header; every other known column present is read too, unknown ones are ignored.
    ///
    /// # Errors
    /// The [`RecordingError`] naming the file and, where it applies, the data row and column.
    pub fn read(path: &Path, required: &[Column]) -> Result<Self, RecordingError> {
        let origin = path.display().to_string();
        let file = File::open(path).map_err(|source| RecordingError::Io {
            origin: origin.clone(),
            source,
        })?;
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(io::BufReader::new(file));
        let csv_error = |row: Option<usize>, e: csv::Error| {
            if e.is_io_error() {
                match e.into_kind() {
                    csv::ErrorKind::Io(source) => RecordingError::Io {
                        origin: origin.clone(),
                        source,
                    },
                    _ => unreachable!("is_io_error"),
                }
            } else {
                RecordingError::Csv {
                    origin: origin.clone(),
                    row,
                    source: e,
                }
            }
        };
        let header = reader
            .byte_headers()
            .map_err(|e| csv_error(None, e))?
            .clone();
        let mut fields: Vec<(Column, usize)> = Vec::new();
        for (i, name) in header.iter().enumerate() {
            let Some(column) = std::str::from_utf8(name).ok().and_then(Column::from_name) else {
                continue;
            };
            if fields.iter().any(|&(c, _)| c == column) {
                return Err(RecordingError::DuplicateColumn {
                    origin,
                    column: column.name(),
                });
            }
            fields.push((column, i));
        }
        if let Some(missing) = Column::ALWAYS
            .iter()
            .chain(required)
            .find(|c| !fields.iter().any(|(f, _)| f == *c))
        {
            return Err(RecordingError::MissingColumn {
                origin,
                column: missing.name(),
            });
        }

        let mut columns: [Option<Vec<f64>>; Column::COUNT] = Default::default();
        for &(column, _) in &fields {
            columns[column.index()] = Some(Vec::new());
        }
        let mut record = csv::ByteRecord::new();
        let mut row = 0;
        while reader
            .read_byte_record(&mut record)
            .map_err(|e| csv_error(Some(row + 1), e))?
        {
            row += 1;
            for &(column, i) in &fields {
                let text = record.get(i).unwrap_or_default();
                let value = std::str::from_utf8(text)
                    .ok()
                    .and_then(|s| s.parse::<f64>().ok())
                    .filter(|v| v.is_finite());
                let Some(value) = value else {
                    let text = String::from_utf8_lossy(text).into_owned();
                    return Err(RecordingError::BadValue {
                        origin,
                        row,
                        column: column.name(),
                        text,
                    });
                };
                if let Some(values) = columns[column.index()].as_mut() {
                    values.push(value);
                }
            }
        }
        let recording = Recording { origin, columns };
        recording.validate()?;
        Ok(recording)
    }

    /// Writes the recording as CSV, atomically (see [`write_atomic`]): the present columns in
    /// [`Column::ALL`] order, every value in its shortest round-trip form.
    ///
    /// # Errors
    /// [`RecordingError::Io`] naming `path`.
    pub fn write(&self, path: &Path) -> Result<(), RecordingError> {
        let present: Vec<(Column, &[f64])> = Column::ALL
            .into_iter()
            .filter_map(|c| self.column(c).map(|values| (c, values)))
            .collect();
        write_atomic(path, |out| {
            let mut writer = csv::Writer::from_writer(out);
            writer.write_record(present.iter().map(|(c, _)| c.name()))?;
            let mut fields: Vec<String> = vec![String::new(); present.len()];
            for k in 0..self.len() {
                for (field, (_, values)) in fields.iter_mut().zip(&present) {
                    field.clear();
                    // `{:?}` is the shortest representation that parses back to the same bits.
                    fmt::Write::write_fmt(field, format_args!("{:?}", values[k]))
                        .map_err(io::Error::other)?;
                }
                writer.write_record(&fields)?;
            }
            writer.flush()
        })
        .map_err(|source| RecordingError::Io {
            origin: path.display().to_string(),
            source,
        })
    }

    /// Where the recording came from (a file name, or `bench:<profile>` for the virtual-bench
    /// profile it was recorded on).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time().len()
    }

    /// Always false: a valid recording holds at least [`Recording::MIN_SAMPLES`] samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The column, if the recording holds it.
    pub fn column(&self, column: Column) -> Option<&[f64]> {
        self.columns[column.index()].as_deref()
    }

    /// The column, or the error naming the recording and the missing column.
    ///
    /// # Errors
    /// [`RecordingError::MissingColumn`].
    pub fn require(&self, column: Column) -> Result<&[f64], RecordingError> {
        self.column(column)
            .ok_or_else(|| RecordingError::MissingColumn {
                origin: self.origin.clone(),
                column: column.name(),
            })
    }

    /// Sample times [s].
    pub fn time(&self) -> &[f64] {
        self.always(Column::Time)
    }

    /// Encoder angles [rad].
    pub fn motor_angle(&self) -> &[f64] {
        self.always(Column::MotorAngle)
    }

    /// Measured q-axis currents [A].
    pub fn motor_current_q(&self) -> &[f64] {
        self.always(Column::MotorCurrentQ)
    }

    /// Adds or replaces columns (for example the estimator outputs) and validates the result.
    ///
    /// # Errors
    /// As [`Recording::new`].
    pub fn with_columns(
        mut self,
        columns: impl IntoIterator<Item = (Column, Vec<f64>)>,
    ) -> Result<Self, RecordingError> {
        for (column, values) in columns {
            self.columns[column.index()] = Some(values);
        }
        self.validate()?;
        Ok(self)
    }

    fn always(&self, column: Column) -> &[f64] {
        // Every constructor validates that the `ALWAYS` columns exist.
        self.columns[column.index()].as_deref().unwrap_or_default()
    }

    fn validate(&self) -> Result<(), RecordingError> {
        let origin = || self.origin.clone();
        if let Some(missing) = Column::ALWAYS
            .into_iter()
            .find(|c| self.column(*c).is_none())
        {
            return Err(RecordingError::MissingColumn {
                origin: origin(),
                column: missing.name(),
            });
        }
        let expected = self.len();
        for column in Column::ALL {
            let Some(values) = self.column(column) else {
                continue;
            };
            if values.len() != expected {
                return Err(RecordingError::Length {
                    origin: origin(),
                    column: column.name(),
                    len: values.len(),
                    expected,
                });
            }
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(RecordingError::BadValue {
                    origin: origin(),
                    row: k + 1,
                    column: column.name(),
                    text: format!("{:?}", values[k]),
                });
            }
        }
        if let Some(k) = self.time().windows(2).position(|w| w[1] <= w[0]) {
            let (previous, value) = (self.time()[k], self.time()[k + 1]);
            return Err(RecordingError::Time {
                origin: origin(),
                row: k + 2,
                previous,
                value,
            });
        }
        if expected < Self::MIN_SAMPLES {
            return Err(RecordingError::TooFewSamples {
                origin: origin(),
                samples: expected,
                min: Self::MIN_SAMPLES,
            });
        }
        Ok(())
    }
}

/// Writes a file atomically: `write` fills a temporary file in the target's directory, which is
/// flushed, synced and then renamed onto `path`. On any error the temporary file is removed, so
/// `path` either keeps its old content or gets the complete new one.
///
/// # Errors
/// The I/O error of creating, writing or renaming the file.
pub fn write_atomic<F>(path: &Path, write: F) -> io::Result<()>
where
    F: FnOnce(&mut BufWriter<&File>) -> io::Result<()>,
{
    let dir = match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir,
        _ => Path::new("."),
    };
    let temp = tempfile::Builder::new().prefix(".tmp-").tempfile_in(dir)?;
    {
        let mut out = BufWriter::new(temp.as_file());
        write(&mut out)?;
        out.flush()?;
    }
    publish(temp, path)
}

/// Completes an atomic write: syncs the complete temporary file (created in the target's
/// directory), makes it an ordinary 0644 file (temporary files are private) and renames it
/// onto `path`. On error the temporary file is removed.
///
/// # Errors
/// The I/O error of syncing, changing the mode or renaming.
pub fn publish(temp: tempfile::NamedTempFile, path: &Path) -> io::Result<()> {
    temp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        temp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    temp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp_columns(n: usize) -> [(Column, Vec<f64>); 3] {
        let time = (0..n).map(|k| k as f64 * 2e-4).collect();
        let angle = (0..n).map(|k| 0.1 * k as f64).collect();
        [
            (Column::Time, time),
            (Column::MotorAngle, angle),
            (Column::MotorCurrentQ, vec![0.5; n]),
        ]
    }

    fn ramp(n: usize) -> Recording {
        Recording::new("memory", ramp_columns(n)).unwrap()
    }

    #[test]
    fn in_memory_recordings_are_validated() {
        assert_eq!(ramp(100).len(), 100);
        let err = ramp(100)
            .with_columns([(Column::ClampForce, vec![1.0; 99])])
            .unwrap_err();
        assert!(
            matches!(
                err,
                RecordingError::Length {
                    column: "clamp_force",
                    len: 99,
                    expected: 100,
                    ..
                }
            ),
            "{err}"
        );
        let mut force = vec![1.0; 100];
        force[41] = f64::NAN;
        let err = ramp(100)
            .with_columns([(Column::ClampForce, force)])
            .unwrap_err();
        assert!(
            matches!(
                err,
                RecordingError::BadValue {
                    row: 42,
                    column: "clamp_force",
                    ..
                }
            ),
            "{err}"
        );
        let err = Recording::new("memory", [(Column::Time, vec![0.0; 200])]).unwrap_err();
        assert!(err.to_string().contains("'motor_angle'"), "{err}");
        assert!(matches!(
            Recording::new("memory", ramp_columns(99)),
            Err(RecordingError::TooFewSamples { samples: 99, .. })
        ));
    }

    #[test]
    fn estimator_columns_are_the_estimator_outputs_in_order() {
        let estimator: Vec<Column> = Column::ALL
            .into_iter()
            .filter(|c| c.output().is_some())
            .collect();
        assert_eq!(estimator, Output::ALL.map(Column::of_output));
        for output in Output::ALL {
            let column = Column::of_output(output);
            assert_eq!(column.output(), Some(output));
            let expected = match output {
                Output::ClampForce => "clamp_force_estimate",
                other => other.name(),
            };
            assert_eq!(column.name(), expected);
        }
        assert_eq!(Column::ClampForce.name(), "clamp_force");
        assert_eq!(Column::ClampForce.output(), None);
    }

    #[test]
    fn require_names_the_recording_and_the_column() {
        let err = ramp(100).require(Column::ClampForceSensor).unwrap_err();
        assert_eq!(
            err.to_string(),
            "memory: required column 'clamp_force_sensor' is missing from the header"
        );
    }

    #[test]
    fn atomic_write_leaves_no_file_behind_on_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        let err = write_atomic(&path, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("boom"))
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        write_atomic(&path, |w| w.write_all(b"whole")).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "whole");
    }
}
