//! Parquet logs (as written by pandas, pyarrow or polars, snappy-compressed or uncompressed):
//! flat columns of floating-point or integer numbers, a null NaN.

use std::fs::File;
use std::path::Path;

use parquet::basic::{LogicalType, Type as PhysicalType};
use parquet::column::reader::{ColumnReader, ColumnReaderImpl};
use parquet::data_type::DataType;
use parquet::errors::ParquetError;
use parquet::file::reader::{FileReader, SerializedFileReader};

use super::log::{allowed, io_error, renamed, select, LogFormat, LogOptions, Table};
use super::{Column, RecordingError};

/// Records decoded per call.
const BATCH: usize = 8192;

/// Reads a Parquet log's selected columns.
pub(super) fn read(
    path: &Path,
    origin: &str,
    options: &LogOptions,
    required: &[Column],
) -> Result<Table, RecordingError> {
    let parquet_error = |source: ParquetError| RecordingError::Parquet {
        origin: origin.to_owned(),
        source,
    };
    let file = File::open(path).map_err(io_error(origin))?;
    let reader = SerializedFileReader::new(file).map_err(parquet_error)?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let headers: Vec<String> = schema.columns().iter().map(|c| c.path().string()).collect();
    let selected = select(origin, &headers, options, required, None)?;
    let mut columns = Vec::with_capacity(selected.len());
    for &(column, i) in &selected {
        let descr = schema.column(i);
        let header = headers[i].clone();
        let numeric = matches!(
            descr.physical_type(),
            PhysicalType::DOUBLE | PhysicalType::FLOAT | PhysicalType::INT32 | PhysicalType::INT64
        );
        let logical = descr.logical_type_ref();
        let number = matches!(logical, None | Some(LogicalType::Integer { .. }));
        if !numeric || !number || descr.max_rep_level() > 0 {
            let found = match logical {
                Some(l) if numeric => format!("{l:?}"),
                _ if descr.max_rep_level() > 0 => "repeated (list)".to_owned(),
                _ => descr.physical_type().to_string(),
            };
            return Err(RecordingError::BadType {
                origin: origin.to_owned(),
                column: column.name(),
                header: Some(header),
                found,
            });
        }
        columns.push((column, header, Vec::new()));
    }
    for g in 0..reader.num_row_groups() {
        let group = reader.get_row_group(g).map_err(parquet_error)?;
        for ((_, _, values), &(_, i)) in columns.iter_mut().zip(&selected) {
            let max_def = schema.column(i).max_def_level();
            let column = group.get_column_reader(i).map_err(parquet_error)?;
            match column {
                ColumnReader::DoubleColumnReader(r) => read_values(r, max_def, values, |v| v),
                ColumnReader::FloatColumnReader(r) => read_values(r, max_def, values, f64::from),
                ColumnReader::Int32ColumnReader(r) => read_values(r, max_def, values, f64::from),
                ColumnReader::Int64ColumnReader(r) => read_values(r, max_def, values, |v| v as f64),
                _ => unreachable!("the physical types are checked above"),
            }
            .map_err(parquet_error)?;
        }
    }
    for (column, header, values) in &columns {
        if let Some(k) = values.iter().position(|&v| !allowed(*column, v)) {
            return Err(RecordingError::BadValue {
                origin: origin.to_owned(),
                row: k + 1,
                line: None,
                column: column.name(),
                header: renamed(*column, header),
                text: format!("{:?}", values[k]),
            });
        }
    }
    Ok(Table {
        format: LogFormat::Parquet,
        delimiter: None,
        columns,
        lines: None,
    })
}

/// Appends a column chunk's values to `out`, NaN for a null.
fn read_values<T: DataType>(
    mut reader: ColumnReaderImpl<T>,
    max_def: i16,
    out: &mut Vec<f64>,
    convert: impl Fn(T::T) -> f64,
) -> Result<(), ParquetError>
where
    T::T: Copy,
{
    let (mut levels, mut values) = (Vec::new(), Vec::new());
    loop {
        levels.clear();
        values.clear();
        let defs = (max_def > 0).then_some(&mut levels);
        let (records, _, _) = reader.read_records(BATCH, defs, None, &mut values)?;
        if records == 0 {
            return Ok(());
        }
        if max_def > 0 {
            let mut present = values.iter();
            for &level in &levels {
                let value = if level == max_def {
                    present.next()
                } else {
                    None
                };
                out.push(value.map_or(f64::NAN, |&v| convert(v)));
            }
        } else {
            out.extend(values.iter().map(|&v| convert(v)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{LogFormat, LogOptions, Recording};
    use super::*;

    /// The fixture written by pyarrow, snappy-compressed (tests/data/make_fixtures.py).
    fn fixture() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pyarrow.parquet")
    }

    #[test]
    fn reads_a_pyarrow_file_with_nulls_and_nan() {
        let options = LogOptions::parse(
            "s",
            &["motor_current_q=Iq_mA".into()],
            &["motor_current_q=1e-3".into()],
        )
        .unwrap();
        let rec = Recording::read_log(&fixture(), &options, &[Column::ClampForceSensor]).unwrap();
        let log = rec.log_report().unwrap();
        assert_eq!(log.format, LogFormat::Parquet);
        assert_eq!((rec.len(), rec.sample_period()), (150, 1e-3));
        assert_eq!(rec.time()[0], 0.5);
        assert_eq!(rec.motor_angle()[7], 0.07);
        // A float32 column, exactly representable.
        assert_eq!(rec.motor_current_q()[10], 2010.0 * 1e-3);
        let force = rec.require(Column::ClampForceSensor).unwrap();
        assert!(force[30].is_nan() && force[31].is_nan());
        assert_eq!((force[29], force[32]), (290.0, 320.0));
        assert_eq!(log.bad_fields[0].column, "clamp_force_sensor");
        assert_eq!(log.bad_fields[0].count, 2);
    }

    #[test]
    fn a_missing_column_gets_a_suggestion() {
        let err = Recording::read(&fixture(), &[]).unwrap_err();
        assert!(
            err.to_string().ends_with(
                "pyarrow.parquet: required column 'motor_current_q' is missing from the header; \
                 the log's unused headers: Iq_mA (--column motor_current_q=HEADER names one)"
            ),
            "{err}"
        );
    }
}
