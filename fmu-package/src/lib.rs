//! Packaging of a model as an `.fmu` archive and the check of a packaged archive. The archive is
//! reproducible: fixed entry order, timestamps and permissions.

use std::fs::{self, File};
use std::io::{Read, Write};
use std::path::Path;

use fmi2::Model;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

const PLATFORM: &str = "linux64";

fn library_entry<M: Model>() -> String {
    format!("binaries/{PLATFORM}/{}.so", M::INFO.model_identifier)
}

/// Writes `out` with `modelDescription.xml`, the shared library named after the model
/// identifier and `documentation/index.html`, and nothing else. Written to a temporary file
/// and renamed, so that a failure leaves no partial archive.
pub fn write_fmu<M: Model>(library: &Path, out: &Path, equations_html: &str) -> Result<(), String> {
    let xml = model_description::generate::<M>()?;
    let doc = model_description::documentation::<M>(equations_html)?;
    let so = fs::read(library).map_err(|e| format!("{}: {e}", library.display()))?;
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let tmp =
        tempfile::NamedTempFile::new_in(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut zip = ZipWriter::new(tmp.reopen().map_err(|e| e.to_string())?);
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(0o644);
    let entries: [(String, &[u8], u32); 3] = [
        ("modelDescription.xml".into(), xml.as_bytes(), 0o644),
        (library_entry::<M>(), &so, 0o755),
        ("documentation/index.html".into(), doc.as_bytes(), 0o644),
    ];
    for (name, bytes, mode) in entries {
        zip.start_file(name.as_str(), options.unix_permissions(mode))
            .map_err(|e| e.to_string())?;
        zip.write_all(bytes).map_err(|e| e.to_string())?;
    }
    zip.finish().map_err(|e| e.to_string())?;
    tmp.persist(out)
        .map_err(|e| format!("{}: {e}", out.display()))?;
    Ok(())
}

/// Fails unless `fmu` holds exactly the three entries of [`write_fmu`] and its XML agrees with
/// the variable table of `M` as compiled into this program.
pub fn check_fmu<M: Model>(fmu: &Path) -> Result<(), String> {
    let file = File::open(fmu).map_err(|e| format!("{}: {e}", fmu.display()))?;
    let mut zip = ZipArchive::new(file).map_err(|e| format!("{}: {e}", fmu.display()))?;
    let mut names: Vec<String> = zip.file_names().map(str::to_owned).collect();
    names.sort();
    let mut expected = vec![
        "documentation/index.html".to_string(),
        library_entry::<M>(),
        "modelDescription.xml".into(),
    ];
    expected.sort();
    if names != expected {
        return Err(format!(
            "{}: entries {names:?}, expected {expected:?}",
            fmu.display()
        ));
    }
    let mut xml = String::new();
    zip.by_name("modelDescription.xml")
        .map_err(|e| e.to_string())?
        .read_to_string(&mut xml)
        .map_err(|e| e.to_string())?;
    model_description::check::<M>(&xml).map_err(|e| format!("{}: {e}", fmu.display()))
}
