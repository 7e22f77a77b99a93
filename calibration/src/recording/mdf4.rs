//! ASAM MDF4 logs (as written by asammdf, CANape, INCA): the channels of the channel group that
//! holds `motor_angle`, physical values (conversions applied), invalid samples NaN. Time is the
//! channel named as `time` (by default `time`), else the group's master channel.

use std::path::Path;

use mf4_rs::api::mdf::MDF;
use mf4_rs::blocks::common::DataType;
use mf4_rs::error::MdfError;

use super::log::{allowed, io_error, renamed, select, LogFormat, LogOptions, Table};
use super::{Column, RecordingError};

/// Reads an MDF4 log's selected channels.
pub(super) fn read(
    path: &Path,
    origin: &str,
    options: &LogOptions,
    required: &[Column],
) -> Result<Table, RecordingError> {
    let mdf_error = |source: MdfError| match source {
        // Its message names a line of the reader's source: said in the log's terms instead.
        MdfError::TooShortBuffer {
            expected, actual, ..
        } => RecordingError::MdfTruncated {
            origin: origin.to_owned(),
            expected,
            actual,
        },
        source => RecordingError::Mdf {
            origin: origin.to_owned(),
            source,
        },
    };
    let bytes = std::fs::read(path).map_err(io_error(origin))?;
    let mdf = MDF::from_bytes(bytes).map_err(mdf_error)?;
    let groups = mdf.channel_groups();
    let names = groups
        .iter()
        .map(|g| {
            g.channels()
                .iter()
                .map(|c| Ok(c.name()?.unwrap_or_default()))
                .collect::<Result<Vec<String>, MdfError>>()
        })
        .collect::<Result<Vec<_>, _>>()
        .map_err(mdf_error)?;
    let angle = options.header(Column::MotorAngle);
    let Some(g) = names.iter().position(|n| n.iter().any(|c| c == angle)) else {
        let mut all: Vec<String> = names.iter().flatten().cloned().collect();
        all.sort();
        all.dedup();
        // `motor_angle` is missing: the error names it (or a `--column` header missing earlier).
        return Err(select(origin, &all, options, required, None)
            .err()
            .unwrap_or_else(|| RecordingError::MissingColumn {
                origin: origin.to_owned(),
                column: Column::MotorAngle.name(),
                header: None,
                suggestion: None,
                hint: String::new(),
            }));
    };
    let channels = groups[g].channels();
    let master = groups[g].master_channel().and_then(|m| {
        channels
            .iter()
            .position(|c| std::ptr::eq(c.block(), m.block()))
    });
    let selected = select(origin, &names[g], options, required, master).map_err(|e| {
        // A channel of another group has another time base.
        let column = match &e {
            RecordingError::MissingColumn { column, .. }
            | RecordingError::MappedHeader { column, .. } => Column::from_name(column),
            _ => None,
        };
        let elsewhere = column.and_then(|c| {
            let header = options.header(c);
            let h = names.iter().position(|n| n.iter().any(|x| x == header))?;
            Some((c, header, h))
        });
        match elsewhere {
            Some((column, channel, group)) => RecordingError::MdfGroup {
                origin: origin.to_owned(),
                column: column.name(),
                channel: channel.to_owned(),
                group,
                expected: g,
                angle: angle.to_owned(),
            },
            None => e,
        }
    })?;
    let mut columns = Vec::with_capacity(selected.len());
    for (column, i) in selected {
        let channel = &channels[i];
        let header = names[g][i].clone();
        let data_type = &channel.block().data_type;
        if !matches!(
            data_type,
            DataType::UnsignedIntegerLE
                | DataType::UnsignedIntegerBE
                | DataType::SignedIntegerLE
                | DataType::SignedIntegerBE
                | DataType::FloatLE
                | DataType::FloatBE
        ) {
            return Err(RecordingError::BadType {
                origin: origin.to_owned(),
                column: column.name(),
                header: Some(header),
                found: format!("{data_type:?}"),
            });
        }
        let values = channel.values_as_f64().map_err(mdf_error)?;
        if let Some(k) = values.iter().position(|&v| !allowed(column, v)) {
            return Err(RecordingError::BadValue {
                origin: origin.to_owned(),
                row: k + 1,
                line: None,
                column: column.name(),
                header: renamed(column, &header),
                text: format!("{:?}", values[k]),
            });
        }
        columns.push((column, header, values));
    }
    Ok(Table {
        format: LogFormat::Mdf4,
        delimiter: None,
        columns,
        lines: None,
    })
}

#[cfg(test)]
mod tests {
    use super::super::{LogFormat, LogOptions, Recording};
    use super::*;

    /// The fixture written by asammdf 8.8 (tests/data/make_fixtures.py).
    fn fixture() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/asammdf.mf4")
    }

    fn options(columns: &[&str], scales: &[&str]) -> LogOptions {
        let strings = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        LogOptions::parse("s", &strings(columns), &strings(scales)).unwrap()
    }

    #[test]
    fn reads_the_float_channels_of_an_asammdf_file() {
        let options = options(&["motor_current_q=Iq_mA"], &["motor_current_q=1e-3"]);
        let rec = Recording::read_log(&fixture(), &options, &[Column::ClampForceSensor]).unwrap();
        let log = rec.log_report().unwrap();
        assert_eq!((log.format, log.delimiter), (LogFormat::Mdf4, None));
        assert_eq!((rec.len(), rec.sample_period()), (150, 1e-3));
        assert_eq!(rec.time()[0], 0.5);
        assert_eq!(rec.motor_angle()[7], 0.07);
        assert_eq!(rec.motor_current_q()[10], 2010.0 * 1e-3);
        assert_eq!(rec.column(Column::ClampForceSensor).unwrap()[149], 1490.0);
        // Invalid samples (invalidation bits) are NaN; the other group's channel is not read.
        assert!(rec.motor_current_q()[20].is_nan() && rec.motor_current_q()[21].is_nan());
        assert_eq!(log.bad_fields.len(), 1);
        assert_eq!(log.bad_fields[0].count, 2);
        assert!(rec.column(Column::MotorSpeed).is_none());
        assert_eq!(log.columns[0].header, "time");
    }

    #[test]
    fn a_truncated_file_is_said_to_end_early() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("cut.mf4");
        let bytes = std::fs::read(fixture()).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = Recording::read_log(&path, &options(&[], &[]), &[]).unwrap_err();
        assert!(matches!(err, RecordingError::MdfTruncated { .. }), "{err}");
        assert!(!err.to_string().contains(".rs:"), "{err}");
    }

    #[test]
    fn refusals_name_the_channel_and_its_group() {
        let err = Recording::read_log(
            &fixture(),
            &options(&["motor_current_q=Iq_mA"], &[]),
            &[Column::MotorSpeed],
        )
        .unwrap_err();
        assert!(
            err.to_string().ends_with(
                "asammdf.mf4: channel 'motor_speed' (motor_speed) is in channel group 1, not in \
                 group 0 with 'motor_angle' (motor_angle); the columns must share one time base"
            ),
            "{err}"
        );
        let err = Recording::read_log(&fixture(), &options(&[], &[]), &[]).unwrap_err();
        assert!(
            err.to_string().ends_with(
                "asammdf.mf4: required column 'motor_current_q' is missing from the header; the \
                 log's unused headers: Iq_mA (--column motor_current_q=HEADER names one)"
            ),
            "{err}"
        );
        let err = Recording::read_log(&fixture(), &options(&["motor_current_q=Iq_ma"], &[]), &[])
            .unwrap_err();
        assert!(
            err.to_string().ends_with(
                "header 'Iq_ma' of --column motor_current_q=Iq_ma is not in the log; did you mean 'Iq_mA'?"
            ),
            "{err}"
        );
    }
}
