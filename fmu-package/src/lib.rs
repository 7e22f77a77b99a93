//! Packaging of a model as an `.fmu` archive and the check of a packaged archive. The archive is
//! reproducible: fixed entry order, timestamps and permissions, so packaging the same inputs
//! twice gives the same bytes.
//!
//! An archive holds `modelDescription.xml`, one shared library per platform packaged,
//! `binaries/<platform>/<modelIdentifier>.<ext>` ([`Platform`]), and `documentation/index.html`,
//! in that order. Every entry, the libraries too, is a plain file of mode 0644: an FMU is a zip
//! of plain files, and loading a shared library (`dlopen`, `LoadLibrary`) needs no executable
//! bit; importers extract the entries with whatever mode they choose. The archive file itself is
//! 0644 as well.

use std::fmt;
use std::fs::{self, File};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use fmi2::Model;
use zip::result::ZipError;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

/// The mode of every entry and of the archive file.
const MODE: u32 = 0o644;

/// The model description's entry.
const MODEL_DESCRIPTION: &str = "modelDescription.xml";

/// The documentation's entry.
const DOCUMENTATION: &str = "documentation/index.html";

/// A platform of FMI 2.0's `binaries/` directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Platform {
    /// 64-bit Linux: `binaries/linux64/<modelIdentifier>.so`.
    Linux64,
    /// 64-bit Windows: `binaries/win64/<modelIdentifier>.dll`.
    Win64,
}

impl Platform {
    /// Every platform, in the order of the archive's entries.
    pub const ALL: [Platform; 2] = [Platform::Linux64, Platform::Win64];

    /// The directory name under `binaries/`.
    pub const fn name(self) -> &'static str {
        match self {
            Platform::Linux64 => "linux64",
            Platform::Win64 => "win64",
        }
    }

    /// The extension of the platform's shared libraries.
    pub const fn extension(self) -> &'static str {
        match self {
            Platform::Linux64 => "so",
            Platform::Win64 => "dll",
        }
    }

    /// The archive entry of the library of the model `model_identifier` on this platform.
    pub fn entry(self, model_identifier: &str) -> String {
        format!(
            "binaries/{}/{model_identifier}.{}",
            self.name(),
            self.extension()
        )
    }
}

impl fmt::Display for Platform {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A platform name other than those of [`Platform::ALL`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("unknown platform '{0}' (known: linux64, win64)")]
pub struct UnknownPlatform(pub String);

impl FromStr for Platform {
    type Err = UnknownPlatform;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Platform::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPlatform(s.to_owned()))
    }
}

/// Why an archive could not be written or was refused. The error behind it (I/O, zip, model
/// description) is its [`source`](std::error::Error::source).
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    /// The model description or documentation could not be generated, or the packaged XML
    /// disagrees with the model's variable table.
    #[error("{}", match fmu { Some(fmu) => format!("{}: modelDescription.xml", fmu.display()), None => "modelDescription.xml".to_owned() })]
    ModelDescription {
        /// The archive checked, if any.
        fmu: Option<PathBuf>,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A file could not be read, created or renamed.
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    /// The archive could not be written or read as a zip.
    #[error("{}", path.display())]
    Zip {
        path: PathBuf,
        #[source]
        source: ZipError,
    },
    /// `write_fmu` was given no library, or two for the same platform.
    #[error("{}: {}", out.display(), match duplicate { Some(p) => format!("two libraries for platform {p}"), None => "no library to package".to_owned() })]
    Libraries {
        out: PathBuf,
        duplicate: Option<Platform>,
    },
    /// The archive's entries are not those [`write_fmu`] writes.
    #[error("{}: entries {found:?}, expected {expected:?}", fmu.display())]
    Entries {
        fmu: PathBuf,
        found: Vec<String>,
        expected: Vec<String>,
    },
    /// The archive holds no library for any platform.
    #[error(
        "{}: no library entry binaries/<platform>/{model_identifier}.<ext> for any platform ({}); entries {found:?}",
        fmu.display(), Platform::ALL.map(Platform::name).join(", ")
    )]
    NoBinaries {
        fmu: PathBuf,
        model_identifier: &'static str,
        found: Vec<String>,
    },
}

/// The entries of the archive of `M` with libraries for `platforms`, in the archive's order:
/// `modelDescription.xml`, the libraries in [`Platform::ALL`] order, `documentation/index.html`.
pub fn expected_entries<M: Model>(platforms: &[Platform]) -> Vec<String> {
    let id = M::INFO.model_identifier;
    std::iter::once(MODEL_DESCRIPTION.to_owned())
        .chain(
            Platform::ALL
                .into_iter()
                .filter(|p| platforms.contains(p))
                .map(|p| p.entry(id)),
        )
        .chain(std::iter::once(DOCUMENTATION.to_owned()))
        .collect()
}

/// Writes `out` with `modelDescription.xml`, each library of `libraries` (platform, the cdylib
/// cargo built) named after the model identifier, and `documentation/index.html`, and nothing
/// else, in the order of [`expected_entries`] whatever the order of `libraries`. Written to a
/// temporary file and renamed, so that a failure leaves no partial archive.
///
/// # Errors
/// No library or two for one platform, an unreadable library, a model description that cannot
/// be generated, or the I/O or zip error of writing `out`.
pub fn write_fmu<M: Model>(
    libraries: &[(Platform, &Path)],
    out: &Path,
    equations_html: &str,
) -> Result<(), PackageError> {
    let mut libraries = libraries.to_vec();
    libraries.sort_by_key(|&(p, _)| p);
    if let Some(w) = libraries.windows(2).find(|w| w[0].0 == w[1].0) {
        return Err(PackageError::Libraries {
            out: out.to_owned(),
            duplicate: Some(w[0].0),
        });
    }
    if libraries.is_empty() {
        return Err(PackageError::Libraries {
            out: out.to_owned(),
            duplicate: None,
        });
    }
    let xml = model_description::generate::<M>().map_err(description(None))?;
    let doc = model_description::documentation::<M>(equations_html).map_err(description(None))?;
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| PackageError::Io { path, source }
    };
    let binaries = libraries
        .iter()
        .map(|&(platform, path)| {
            fs::read(path)
                .map(|bytes| (platform.entry(M::INFO.model_identifier), bytes))
                .map_err(io(path))
        })
        .collect::<Result<Vec<_>, _>>()?;

    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    fs::create_dir_all(dir).map_err(io(dir))?;
    let tmp = tempfile::NamedTempFile::new_in(dir).map_err(io(dir))?;
    let zip_error = |source| PackageError::Zip {
        path: out.to_owned(),
        source,
    };
    let mut zip = ZipWriter::new(tmp.reopen().map_err(io(out))?);
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Deflated)
        .last_modified_time(DateTime::default())
        .unix_permissions(MODE);
    let entries = std::iter::once((MODEL_DESCRIPTION, xml.as_bytes()))
        .chain(
            binaries
                .iter()
                .map(|(name, bytes)| (name.as_str(), &bytes[..])),
        )
        .chain(std::iter::once((DOCUMENTATION, doc.as_bytes())));
    for (name, bytes) in entries {
        zip.start_file(name, options).map_err(zip_error)?;
        zip.write_all(bytes).map_err(io(out))?;
    }
    zip.finish()
        .map_err(zip_error)?
        .sync_all()
        .map_err(io(out))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(fs::Permissions::from_mode(MODE))
            .map_err(io(out))?;
    }
    tmp.persist(out).map_err(|e| io(out)(e.error))?;
    Ok(())
}

/// Fails unless `fmu` holds exactly the entries [`write_fmu`] writes for the platforms it has
/// libraries for, at least one, each named `binaries/<platform>/<modelIdentifier>.<ext>`, and
/// its XML agrees with the variable table of `M` as compiled into this program. Returns the
/// platforms packaged, in [`Platform::ALL`] order.
///
/// # Errors
/// The entries found and expected, no library, or the I/O, zip or model-description error.
pub fn check_fmu<M: Model>(fmu: &Path) -> Result<Vec<Platform>, PackageError> {
    let file = File::open(fmu).map_err(|source| PackageError::Io {
        path: fmu.to_owned(),
        source,
    })?;
    let zip_error = |source| PackageError::Zip {
        path: fmu.to_owned(),
        source,
    };
    let mut zip = ZipArchive::new(file).map_err(zip_error)?;
    let found: Vec<String> = zip.file_names().map(str::to_owned).collect();
    let id = M::INFO.model_identifier;
    let platforms: Vec<Platform> = Platform::ALL
        .into_iter()
        .filter(|p| found.contains(&p.entry(id)))
        .collect();
    if platforms.is_empty() {
        return Err(PackageError::NoBinaries {
            fmu: fmu.to_owned(),
            model_identifier: id,
            found,
        });
    }
    let expected = expected_entries::<M>(&platforms);
    let mut sorted = (found.clone(), expected.clone());
    sorted.0.sort();
    sorted.1.sort();
    if sorted.0 != sorted.1 {
        return Err(PackageError::Entries {
            fmu: fmu.to_owned(),
            found,
            expected,
        });
    }
    let mut xml = String::new();
    zip.by_name(MODEL_DESCRIPTION)
        .map_err(zip_error)?
        .read_to_string(&mut xml)
        .map_err(|source| PackageError::Io {
            path: fmu.to_owned(),
            source,
        })?;
    model_description::check::<M>(&xml).map_err(description(Some(fmu)))?;
    Ok(platforms)
}

/// The [`PackageError::ModelDescription`] of an error of `model_description`.
fn description<E>(fmu: Option<&Path>) -> impl FnOnce(E) -> PackageError
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
{
    let fmu = fmu.map(Path::to_owned);
    move |source| PackageError::ModelDescription {
        fmu,
        source: source.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use estimator_fmu::{EstimatorFmu, EQUATIONS_HTML};

    const ID: &str = "EmbForceEstimator";

    /// Packs fake libraries for `platforms` (given in reverse order) into `dir/name`.
    fn pack(dir: &Path, name: &str, platforms: &[Platform]) -> PathBuf {
        let libraries: Vec<(Platform, PathBuf)> = platforms
            .iter()
            .rev()
            .map(|&p| {
                let path = dir.join(format!("lib.{}", p.extension()));
                fs::write(&path, format!("not really a {p} library")).unwrap();
                (p, path)
            })
            .collect();
        let libraries: Vec<(Platform, &Path)> =
            libraries.iter().map(|(p, l)| (*p, l.as_path())).collect();
        let out = dir.join(name);
        write_fmu::<EstimatorFmu>(&libraries, &out, EQUATIONS_HTML).unwrap();
        out
    }

    #[test]
    fn entries_in_fixed_order_plain_files_and_byte_identical_on_repeat() {
        let dir = tempfile::tempdir().unwrap();
        let a = pack(dir.path(), "a.fmu", &Platform::ALL);
        let b = pack(dir.path(), "b.fmu", &Platform::ALL);
        assert_eq!(fs::read(&a).unwrap(), fs::read(&b).unwrap());
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = fs::metadata(&a).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o644);
        }
        let mut zip = ZipArchive::new(File::open(&a).unwrap()).unwrap();
        let ordered: Vec<String> = (0..zip.len())
            .map(|i| zip.by_index(i).unwrap().name().to_owned())
            .collect();
        assert_eq!(
            ordered,
            [
                "modelDescription.xml",
                "binaries/linux64/EmbForceEstimator.so",
                "binaries/win64/EmbForceEstimator.dll",
                "documentation/index.html"
            ]
        );
        assert_eq!(ordered, expected_entries::<EstimatorFmu>(&Platform::ALL));
        for i in 0..zip.len() {
            let entry = zip.by_index(i).unwrap();
            assert_eq!(entry.unix_mode(), Some(0o100644), "{}", entry.name());
        }
        assert_eq!(check_fmu::<EstimatorFmu>(&a).unwrap(), Platform::ALL);
    }

    #[test]
    fn one_platform_is_enough_and_none_or_two_of_one_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        for platform in Platform::ALL {
            let fmu = pack(dir.path(), &format!("{platform}.fmu"), &[platform]);
            assert_eq!(check_fmu::<EstimatorFmu>(&fmu).unwrap(), [platform]);
        }
        let lib = dir.path().join("lib.so");
        let out = dir.path().join("x.fmu");
        let err = write_fmu::<EstimatorFmu>(&[], &out, "").unwrap_err();
        assert!(err.to_string().ends_with("no library to package"), "{err}");
        let twice = [
            (Platform::Linux64, lib.as_path()),
            (Platform::Linux64, &lib),
        ];
        let err = write_fmu::<EstimatorFmu>(&twice, &out, "").unwrap_err();
        assert!(
            err.to_string()
                .ends_with("two libraries for platform linux64"),
            "{err}"
        );
        assert!(!out.exists());
        let err = write_fmu::<EstimatorFmu>(
            &[(Platform::Linux64, &dir.path().join("missing.so"))],
            &out,
            "",
        )
        .unwrap_err();
        assert!(matches!(err, PackageError::Io { .. }), "{err}");
        assert!(!out.exists());
    }

    /// Writes an archive of the given entries (the real model description).
    fn archive(path: &Path, names: &[&str]) {
        let mut zip = ZipWriter::new(File::create(path).unwrap());
        for &name in names {
            zip.start_file(name, SimpleFileOptions::default()).unwrap();
            let bytes = if name == MODEL_DESCRIPTION {
                model_description::generate::<EstimatorFmu>().unwrap()
            } else {
                String::new()
            };
            zip.write_all(bytes.as_bytes()).unwrap();
        }
        zip.finish().unwrap();
    }

    #[test]
    fn misnamed_or_missing_libraries_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let fmu = dir.path().join("x.fmu");
        archive(&fmu, &[MODEL_DESCRIPTION, DOCUMENTATION]);
        let err = check_fmu::<EstimatorFmu>(&fmu).unwrap_err();
        assert!(matches!(err, PackageError::NoBinaries { .. }), "{err}");
        archive(
            &fmu,
            &[
                MODEL_DESCRIPTION,
                "binaries/win64/EmbForceEstimator.so",
                DOCUMENTATION,
            ],
        );
        assert!(matches!(
            check_fmu::<EstimatorFmu>(&fmu),
            Err(PackageError::NoBinaries { .. })
        ));
        archive(
            &fmu,
            &[
                MODEL_DESCRIPTION,
                "binaries/linux64/EmbForceEstimator.so",
                "binaries/win64/EmbForceEstimator.so",
                DOCUMENTATION,
            ],
        );
        let err = check_fmu::<EstimatorFmu>(&fmu).unwrap_err();
        assert!(
            err.to_string().contains(
                "expected [\"modelDescription.xml\", \"binaries/linux64/EmbForceEstimator.so\""
            ),
            "{err}"
        );
        archive(
            &fmu,
            &[MODEL_DESCRIPTION, &Platform::Win64.entry(ID), DOCUMENTATION],
        );
        assert_eq!(check_fmu::<EstimatorFmu>(&fmu).unwrap(), [Platform::Win64]);
    }

    #[test]
    fn platforms_parse_by_name() {
        assert_eq!("win64".parse::<Platform>().unwrap(), Platform::Win64);
        assert_eq!(
            "linux32".parse::<Platform>().unwrap_err().to_string(),
            "unknown platform 'linux32' (known: linux64, win64)"
        );
    }
}
