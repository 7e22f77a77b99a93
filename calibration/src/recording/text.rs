//! Text logs: CSV with `,`, `;` or tab between fields (the one the header line holds most of),
//! `#` comment lines and blank lines skipped, CRLF or LF line ends, fields trimmed; an empty
//! field or `NaN` is NaN.

use std::fs::File;
use std::io::{BufRead, BufReader, Seek, SeekFrom};
use std::path::Path;

use super::log::{allowed, io_error, renamed, select, LogFormat, LogOptions, Table};
use super::{Column, RecordingError};

/// The delimiters told apart, in order of preference on a tie.
const DELIMITERS: [u8; 3] = [b',', b';', b'\t'];

/// Reads a text log's selected columns.
pub(super) fn read(
    path: &Path,
    origin: &str,
    options: &LogOptions,
    required: &[Column],
) -> Result<Table, RecordingError> {
    let mut input = BufReader::new(File::open(path).map_err(io_error(origin))?);
    let delimiter = detect_delimiter(&mut input, origin)?;
    input.seek(SeekFrom::Start(0)).map_err(io_error(origin))?;
    let record_lines = record_lines(&mut input, origin)?;
    input.seek(SeekFrom::Start(0)).map_err(io_error(origin))?;
    let mut reader = csv::ReaderBuilder::new()
        .delimiter(delimiter)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(input);
    let csv_error = |row: Option<usize>, e: csv::Error| {
        if e.is_io_error() {
            match e.into_kind() {
                csv::ErrorKind::Io(source) => RecordingError::Io {
                    origin: origin.to_owned(),
                    source,
                },
                _ => unreachable!("is_io_error"),
            }
        } else {
            RecordingError::Csv {
                origin: origin.to_owned(),
                row,
                source: e,
            }
        }
    };
    let headers: Vec<String> = reader
        .byte_headers()
        .map_err(|e| csv_error(None, e))?
        .iter()
        .map(|h| String::from_utf8_lossy(h).into_owned())
        .collect();
    let selected = select(origin, &headers, options, required, None)?;
    let mut columns: Vec<(Column, String, Vec<f64>)> = selected
        .iter()
        .map(|&(c, i)| (c, headers[i].clone(), Vec::new()))
        .collect();
    let mut lines = Vec::new();
    let mut record = csv::ByteRecord::new();
    let mut row = 0;
    let rows = record_lines.len().saturating_sub(1);
    while reader.read_byte_record(&mut record).map_err(|e| {
        // The last line short of fields: a log cut off while it was written.
        match (e.kind(), row + 1 == rows) {
            (
                csv::ErrorKind::UnequalLengths {
                    expected_len, len, ..
                },
                true,
            ) => RecordingError::Truncated {
                origin: origin.to_owned(),
                line: record_lines[rows],
                fields: *len,
                expected: *expected_len,
            },
            _ => csv_error(Some(row + 1), e),
        }
    })? {
        row += 1;
        let line = record_lines.get(row).copied().unwrap_or(0);
        lines.push(line);
        for ((column, header, values), &(_, i)) in columns.iter_mut().zip(&selected) {
            let text = record.get(i).unwrap_or_default();
            let value = std::str::from_utf8(text).ok().and_then(|s| {
                if s.is_empty() {
                    Some(f64::NAN)
                } else {
                    s.parse::<f64>().ok()
                }
            });
            match value {
                Some(v) if allowed(*column, v) => values.push(v),
                _ => {
                    return Err(RecordingError::BadValue {
                        origin: origin.to_owned(),
                        row,
                        line: Some(line),
                        column: column.name(),
                        header: renamed(*column, header),
                        text: String::from_utf8_lossy(text).into_owned(),
                    })
                }
            }
        }
    }
    Ok(Table {
        format: LogFormat::Csv,
        delimiter: Some(char::from(delimiter)),
        columns,
        lines: Some(lines),
    })
}

/// The 1-based file line of every CSV record, the header first: every line but the empty ones
/// and the `#` comments, which the CSV reader skips. Counted here because the reader's own line
/// numbers lag after CRLF line ends and skipped lines (a field with a quoted line break would
/// shift them too; numeric logs have none).
fn record_lines(input: &mut impl BufRead, origin: &str) -> Result<Vec<usize>, RecordingError> {
    let mut lines = Vec::new();
    let mut line = Vec::new();
    let mut number = 0;
    loop {
        line.clear();
        if input
            .read_until(b'\n', &mut line)
            .map_err(io_error(origin))?
            == 0
        {
            return Ok(lines);
        }
        number += 1;
        let content = line.strip_suffix(b"\n").unwrap_or(&line);
        let content = content.strip_suffix(b"\r").unwrap_or(content);
        if !content.is_empty() && !content.starts_with(b"#") {
            lines.push(number);
        }
    }
}

/// The delimiter the header line (the first line neither blank nor a `#` comment) holds most
/// of, outside quotes.
fn detect_delimiter(input: &mut impl BufRead, origin: &str) -> Result<u8, RecordingError> {
    let mut line = Vec::new();
    let mut number = 0;
    loop {
        line.clear();
        if input
            .read_until(b'\n', &mut line)
            .map_err(io_error(origin))?
            == 0
        {
            return Err(RecordingError::Empty {
                origin: origin.to_owned(),
            });
        }
        number += 1;
        let trimmed = line.trim_ascii();
        if !trimmed.is_empty() && !trimmed.starts_with(b"#") {
            break;
        }
    }
    let mut counts = [0usize; DELIMITERS.len()];
    let mut quoted = false;
    for &b in &line {
        if b == b'"' {
            quoted = !quoted;
        } else if let Some(i) = DELIMITERS.iter().position(|&d| d == b && !quoted) {
            counts[i] += 1;
        }
    }
    let best = (0..DELIMITERS.len()).fold(0, |b, i| if counts[i] > counts[b] { i } else { b });
    if counts[best] == 0 {
        return Err(RecordingError::NoDelimiter {
            origin: origin.to_owned(),
            line: number,
            header: String::from_utf8_lossy(line.trim_ascii()).into_owned(),
        });
    }
    Ok(DELIMITERS[best])
}
