//! Packaging of a model as an `.fmu` archive and the check of a packaged archive. The archive is
//! reproducible: fixed entry order, timestamps and permissions, so packaging the same inputs
//! twice gives the same bytes.
//!
//! An archive holds `modelDescription.xml`, one shared library per platform packaged,
//! `binaries/<platform>/<modelIdentifier>.<ext>` ([`Platform`]), the model's resource files
//! `resources/<name>` (sorted by name; the estimator's `parameters.json`), and
//! `documentation/index.html`, in that order. The XML and the documentation give the start
//! values of the start model packaged, which the binary reads back from the resources at
//! instantiation ([`Model::instantiate`]), so XML, resources and binary agree. Every entry, the libraries too, is a plain file of mode 0644: an FMU is a zip
//! of plain files, and loading a shared library (`dlopen`, `LoadLibrary`) needs no executable
//! bit; importers extract the entries with whatever mode they choose. The archive file itself is
//! 0644 as well.

use std::fmt;
use std::fs::{self, File};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use fmi2::{Logger, Model};
use zip::result::ZipError;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

/// The mode of every entry and of the archive file.
const MODE: u32 = 0o644;

/// The model description's entry.
const MODEL_DESCRIPTION: &str = "modelDescription.xml";

/// The documentation's entry.
const DOCUMENTATION: &str = "documentation/index.html";

/// The directory of the resource entries.
const RESOURCES: &str = "resources/";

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
    /// A resource name that is not a plain file name, or given twice.
    #[error("{}: resource name {name:?} is not a plain file name or is given twice", out.display())]
    Resource { out: PathBuf, name: String },
    /// The model refused its packaged resources ([`Model::instantiate`]).
    #[error("{}: the model refuses its resources/", fmu.display())]
    Start {
        fmu: PathBuf,
        #[source]
        source: fmi2::InitError,
    },
    /// [`built_libraries`] found the library for no platform.
    #[error(
        "no library of {model_identifier} built (looked for {}); run ./build-fmu or give --library PLATFORM=PATH",
        looked.iter().map(|l| l.display().to_string()).collect::<Vec<_>>().join(", ")
    )]
    NotBuilt {
        model_identifier: &'static str,
        looked: Vec<PathBuf>,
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

/// The entries of the archive of `M` with libraries for `platforms` and the resource files
/// `resources`, in the archive's order: `modelDescription.xml`, the libraries in
/// [`Platform::ALL`] order, `resources/<name>` sorted by name, `documentation/index.html`.
pub fn expected_entries<M: Model>(platforms: &[Platform], resources: &[&str]) -> Vec<String> {
    let id = M::INFO.model_identifier;
    let mut resources: Vec<String> = resources
        .iter()
        .map(|r| format!("{RESOURCES}{r}"))
        .collect();
    resources.sort();
    std::iter::once(MODEL_DESCRIPTION.to_owned())
        .chain(
            Platform::ALL
                .into_iter()
                .filter(|p| platforms.contains(p))
                .map(|p| p.entry(id)),
        )
        .chain(resources)
        .chain(std::iter::once(DOCUMENTATION.to_owned()))
        .collect()
}

/// The libraries of `M` of the last build under the cargo target directory `target`: for each
/// platform the first file found of `<target>/x86_64-unknown-linux-gnu/release/lib<id>.so`
/// (the zig build for old glibc) then `<target>/release/lib<id>.so` for linux64, and
/// `<target>/x86_64-pc-windows-gnu/release/<id>.dll` for win64.
///
/// # Errors
/// [`PackageError::NotBuilt`], naming the files looked for, if none is found.
pub fn built_libraries<M: Model>(target: &Path) -> Result<Vec<(Platform, PathBuf)>, PackageError> {
    let id = M::INFO.model_identifier;
    let candidates = |platform| match platform {
        Platform::Linux64 => vec![
            target.join(format!("x86_64-unknown-linux-gnu/release/lib{id}.so")),
            target.join(format!("release/lib{id}.so")),
        ],
        Platform::Win64 => vec![target.join(format!("x86_64-pc-windows-gnu/release/{id}.dll"))],
    };
    let found: Vec<(Platform, PathBuf)> = Platform::ALL
        .into_iter()
        .filter_map(|p| {
            candidates(p)
                .into_iter()
                .find(|l| l.is_file())
                .map(|l| (p, l))
        })
        .collect();
    if found.is_empty() {
        return Err(PackageError::NotBuilt {
            model_identifier: id,
            looked: Platform::ALL.into_iter().flat_map(candidates).collect(),
        });
    }
    Ok(found)
}

/// A resource name is one path component: no separator, not `.` or `..`, not empty.
fn plain_file_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\'])
}

/// Writes `out` with `modelDescription.xml` and `documentation/index.html` of `M` starting as
/// `start`, each library of `libraries` (platform, the cdylib cargo built) named after the
/// model identifier, and each resource file of `resources` (name, bytes) as
/// `resources/<name>`, and nothing else, in the order of [`expected_entries`] whatever the
/// order of the arguments. `resources` must be what [`Model::instantiate`] reads back as
/// `start` (e.g. the estimator's parameter file of the same parameters): [`check_fmu`] verifies
/// it. Written to a temporary file and renamed, so that a failure leaves no partial archive.
///
/// # Errors
/// No library or two for one platform, a resource name that is no plain file name or given
/// twice, an unreadable library, a model description that cannot be generated, or the I/O or
/// zip error of writing `out`.
pub fn write_fmu<M: Model>(
    start: &M,
    libraries: &[(Platform, &Path)],
    resources: &[(&str, &[u8])],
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
    let mut resources = resources.to_vec();
    resources.sort_by_key(|&(name, _)| name);
    let misnamed = resources.iter().find(|(name, _)| !plain_file_name(name));
    let twice = resources
        .windows(2)
        .find(|w| w[0].0 == w[1].0)
        .map(|w| &w[0]);
    if let Some((name, _)) = misnamed.or(twice) {
        return Err(PackageError::Resource {
            out: out.to_owned(),
            name: (*name).to_owned(),
        });
    }
    let resources: Vec<(String, &[u8])> = resources
        .into_iter()
        .map(|(name, bytes)| (format!("{RESOURCES}{name}"), bytes))
        .collect();
    let xml = model_description::generate_for(start).map_err(description(None))?;
    let doc =
        model_description::documentation_for(start, equations_html).map_err(description(None))?;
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
        .chain(
            resources
                .iter()
                .map(|(name, bytes)| (name.as_str(), *bytes)),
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

/// What [`check_fmu`] found in a valid archive.
#[derive(Debug)]
pub struct Packaged<M> {
    /// The platforms packaged, in [`Platform::ALL`] order.
    pub platforms: Vec<Platform>,
    /// The start model the packaged resources give ([`Model::instantiate`]).
    pub start: M,
}

/// Fails unless `fmu` holds exactly the entries [`write_fmu`] writes for the platforms it has
/// libraries for, at least one, each named `binaries/<platform>/<modelIdentifier>.<ext>`, and
/// for the resource files it has; the model, as compiled into this program, accepts those
/// resources ([`Model::instantiate`] on them, extracted); and the XML agrees with the variable
/// table of `M` and the start values of that start model.
///
/// # Errors
/// The entries found and expected, no library, the model's refusal of the resources, or the
/// I/O, zip or model-description error.
pub fn check_fmu<M: Model>(fmu: &Path) -> Result<Packaged<M>, PackageError> {
    let io = |source| PackageError::Io {
        path: fmu.to_owned(),
        source,
    };
    let file = File::open(fmu).map_err(io)?;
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
    let resources: Vec<&str> = found
        .iter()
        .filter_map(|name| name.strip_prefix(RESOURCES))
        .filter(|name| plain_file_name(name))
        .collect();
    let expected = expected_entries::<M>(&platforms, &resources);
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
    // The resources as the importer sees them: extracted into a directory named resources.
    let tmp = tempfile::tempdir().map_err(io)?;
    let dir = tmp.path().join("resources");
    fs::create_dir(&dir).map_err(io)?;
    for name in &resources {
        let mut bytes = Vec::new();
        zip.by_name(&format!("{RESOURCES}{name}"))
            .map_err(zip_error)?
            .read_to_end(&mut bytes)
            .map_err(io)?;
        fs::write(dir.join(name), bytes).map_err(io)?;
    }
    let silent = Logger::new(None, std::ptr::null_mut(), c"fmu-package".into(), false);
    let start = M::instantiate(Some(&dir), &silent).map_err(|source| PackageError::Start {
        fmu: fmu.to_owned(),
        source,
    })?;
    let mut xml = String::new();
    zip.by_name(MODEL_DESCRIPTION)
        .map_err(zip_error)?
        .read_to_string(&mut xml)
        .map_err(io)?;
    model_description::check_for(&xml, &start).map_err(description(Some(fmu)))?;
    Ok(Packaged { platforms, start })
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
    use emb_force::estimator::EstimatorParams;
    use estimator_fmu::{parameters, EstimatorFmu, EQUATIONS_HTML, PARAMETERS_FILE};

    const ID: &str = "EmbForceEstimator";

    /// Tuned-looking parameters, other than the documented defaults.
    fn tuned() -> EstimatorParams {
        EstimatorParams {
            process_noise: 2.1122064901828042e-4,
            measurement_noise: 5.390479656943713e-3,
            ..EstimatorParams::DOCUMENTED
        }
    }

    /// Fake libraries for `platforms` (in reverse order) in `dir`.
    fn fake_libraries(dir: &Path, platforms: &[Platform]) -> Vec<(Platform, PathBuf)> {
        platforms
            .iter()
            .rev()
            .map(|&p| {
                let path = dir.join(format!("lib.{}", p.extension()));
                fs::write(&path, format!("not really a {p} library")).unwrap();
                (p, path)
            })
            .collect()
    }

    /// Packs fake libraries for `platforms` with the parameters `p` into `dir/name`.
    fn pack_with(dir: &Path, name: &str, platforms: &[Platform], p: &EstimatorParams) -> PathBuf {
        let libraries = fake_libraries(dir, platforms);
        let libraries: Vec<(Platform, &Path)> =
            libraries.iter().map(|(p, l)| (*p, l.as_path())).collect();
        let out = dir.join(name);
        let json = parameters::to_json(p);
        write_fmu(
            &EstimatorFmu::new(p),
            &libraries,
            &[(PARAMETERS_FILE, json.as_bytes())],
            &out,
            EQUATIONS_HTML,
        )
        .unwrap();
        out
    }

    fn pack(dir: &Path, name: &str, platforms: &[Platform]) -> PathBuf {
        pack_with(dir, name, platforms, &tuned())
    }

    fn read_entry(fmu: &Path, name: &str) -> String {
        let mut zip = ZipArchive::new(File::open(fmu).unwrap()).unwrap();
        let mut text = String::new();
        zip.by_name(name)
            .unwrap()
            .read_to_string(&mut text)
            .unwrap();
        text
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
                "resources/parameters.json",
                "documentation/index.html"
            ]
        );
        assert_eq!(
            ordered,
            expected_entries::<EstimatorFmu>(&Platform::ALL, &[PARAMETERS_FILE])
        );
        for i in 0..zip.len() {
            let entry = zip.by_index(i).unwrap();
            assert_eq!(entry.unix_mode(), Some(0o100644), "{}", entry.name());
        }
        let packaged = check_fmu::<EstimatorFmu>(&a).unwrap();
        assert_eq!(packaged.platforms, Platform::ALL);
        assert_eq!(*packaged.start.params(), tuned());
    }

    #[test]
    fn xml_documentation_and_resources_give_the_same_start_values() {
        let dir = tempfile::tempdir().unwrap();
        let fmu = pack(dir.path(), "x.fmu", &[Platform::Linux64]);
        let json = read_entry(&fmu, "resources/parameters.json");
        assert_eq!(json, parameters::to_json(&tuned()));
        assert!(
            json.contains("\"process_noise\": 0.00021122064901828042,"),
            "{json}"
        );
        let xml = read_entry(&fmu, MODEL_DESCRIPTION);
        let md = model_description::parse(&xml).unwrap();
        let start = |name: &str| {
            let v = md
                .model_variables
                .variables
                .iter()
                .find(|v| v.name == name)
                .unwrap();
            v.real.as_ref().unwrap().start.clone().unwrap()
        };
        assert_eq!(start("process_noise"), "0.00021122064901828042");
        assert_eq!(start("measurement_noise"), "0.005390479656943713");
        assert_eq!(start("stiffness_a1"), "147.8");
        assert_eq!(md.guid, fmi2::table::guid_of(&EstimatorFmu::new(&tuned())));
        assert_ne!(md.guid, fmi2::table::guid::<EstimatorFmu>());
        let doc = read_entry(&fmu, DOCUMENTATION);
        assert!(doc.contains("<td>0.00021122064901828042</td>"), "{doc}");
        assert!(doc.contains(&md.guid));
    }

    /// Rewrites `fmu` into `out` with the entry `name` replaced by `bytes` (or dropped).
    fn tamper(fmu: &Path, out: &Path, name: &str, bytes: Option<&[u8]>) {
        let mut zip = ZipArchive::new(File::open(fmu).unwrap()).unwrap();
        let mut w = ZipWriter::new(File::create(out).unwrap());
        for i in 0..zip.len() {
            let mut entry = zip.by_index(i).unwrap();
            let mut original = Vec::new();
            entry.read_to_end(&mut original).unwrap();
            let bytes = if entry.name() == name {
                bytes
            } else {
                Some(&original[..])
            };
            if let Some(bytes) = bytes {
                w.start_file(entry.name(), SimpleFileOptions::default())
                    .unwrap();
                w.write_all(bytes).unwrap();
            }
        }
        w.finish().unwrap();
    }

    #[test]
    fn resources_that_disagree_with_the_xml_or_are_missing_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let fmu = pack(dir.path(), "x.fmu", &[Platform::Linux64]);
        let bad = dir.path().join("bad.fmu");
        let name = "resources/parameters.json";

        let documented = parameters::to_json(&EstimatorParams::DOCUMENTED);
        tamper(&fmu, &bad, name, Some(documented.as_bytes()));
        let err = check_fmu::<EstimatorFmu>(&bad).unwrap_err();
        assert!(
            matches!(err, PackageError::ModelDescription { .. }),
            "{err}"
        );
        let source = std::error::Error::source(&err).unwrap().to_string();
        assert!(source.starts_with("guid {"), "{source}");

        tamper(&fmu, &bad, name, Some(br#"{"process_noise": -1}"#));
        let err = check_fmu::<EstimatorFmu>(&bad).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("{}: the model refuses its resources/", bad.display())
        );
        let source = std::error::Error::source(&err).unwrap().to_string();
        assert!(
            source.ends_with("resources/parameters.json: process_noise = -1 must be >= 0"),
            "{source}"
        );

        tamper(&fmu, &bad, name, None);
        let err = check_fmu::<EstimatorFmu>(&bad).unwrap_err();
        assert!(matches!(err, PackageError::Start { .. }), "{err}");
        let source = fmi2::Chain(std::error::Error::source(&err).unwrap()).to_string();
        assert!(
            source.contains("resources/parameters.json: No such file"),
            "{source}"
        );
    }

    #[test]
    fn one_platform_is_enough_and_none_or_two_of_one_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        for platform in Platform::ALL {
            let fmu = pack(dir.path(), &format!("{platform}.fmu"), &[platform]);
            assert_eq!(
                check_fmu::<EstimatorFmu>(&fmu).unwrap().platforms,
                [platform]
            );
        }
        let start = EstimatorFmu::default();
        let lib = dir.path().join("lib.so");
        let out = dir.path().join("x.fmu");
        let err = write_fmu(&start, &[], &[], &out, "").unwrap_err();
        assert!(err.to_string().ends_with("no library to package"), "{err}");
        let twice = [
            (Platform::Linux64, lib.as_path()),
            (Platform::Linux64, &lib),
        ];
        let err = write_fmu(&start, &twice, &[], &out, "").unwrap_err();
        assert!(
            err.to_string()
                .ends_with("two libraries for platform linux64"),
            "{err}"
        );
        assert!(!out.exists());
        let err = write_fmu(
            &start,
            &[(Platform::Linux64, &dir.path().join("missing.so"))],
            &[],
            &out,
            "",
        )
        .unwrap_err();
        assert!(matches!(err, PackageError::Io { .. }), "{err}");
        assert!(!out.exists());
    }

    #[test]
    fn resource_names_must_be_plain_and_unique() {
        let dir = tempfile::tempdir().unwrap();
        let lib = dir.path().join("lib.so");
        fs::write(&lib, "so").unwrap();
        let out = dir.path().join("x.fmu");
        let start = EstimatorFmu::default();
        for resources in [
            &[("../evil.json", &b"{}"[..])][..],
            &[("sub/p.json", b"{}")],
            &[("", b"{}")],
            &[("p.json", b"{}"), ("p.json", b"{}")],
        ] {
            let err =
                write_fmu(&start, &[(Platform::Linux64, &lib)], resources, &out, "").unwrap_err();
            assert!(matches!(err, PackageError::Resource { .. }), "{err}");
            assert!(!out.exists());
        }
    }

    /// Writes an archive of the given entries (the real model description of the documented
    /// defaults, and their parameter file).
    fn archive(path: &Path, names: &[&str]) {
        let start = EstimatorFmu::default();
        let mut zip = ZipWriter::new(File::create(path).unwrap());
        for &name in names {
            zip.start_file(name, SimpleFileOptions::default()).unwrap();
            let bytes = match name {
                MODEL_DESCRIPTION => model_description::generate_for(&start).unwrap(),
                "resources/parameters.json" => parameters::to_json(start.params()),
                _ => String::new(),
            };
            zip.write_all(bytes.as_bytes()).unwrap();
        }
        zip.finish().unwrap();
    }

    #[test]
    fn misnamed_or_missing_libraries_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let fmu = dir.path().join("x.fmu");
        let params = "resources/parameters.json";
        archive(&fmu, &[MODEL_DESCRIPTION, params, DOCUMENTATION]);
        let err = check_fmu::<EstimatorFmu>(&fmu).unwrap_err();
        assert!(matches!(err, PackageError::NoBinaries { .. }), "{err}");
        archive(
            &fmu,
            &[
                MODEL_DESCRIPTION,
                "binaries/win64/EmbForceEstimator.so",
                params,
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
                params,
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
            &[
                MODEL_DESCRIPTION,
                &Platform::Win64.entry(ID),
                params,
                "resources/sub/x.json",
                DOCUMENTATION,
            ],
        );
        assert!(matches!(
            check_fmu::<EstimatorFmu>(&fmu),
            Err(PackageError::Entries { .. })
        ));
        archive(
            &fmu,
            &[
                MODEL_DESCRIPTION,
                &Platform::Win64.entry(ID),
                params,
                DOCUMENTATION,
            ],
        );
        let packaged = check_fmu::<EstimatorFmu>(&fmu).unwrap();
        assert_eq!(packaged.platforms, [Platform::Win64]);
        assert_eq!(*packaged.start.params(), EstimatorParams::DOCUMENTED);
    }

    #[test]
    fn the_last_build_gives_every_platform_found() {
        let target = tempfile::tempdir().unwrap();
        let t = target.path();
        let err = built_libraries::<EstimatorFmu>(t).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "no library of EmbForceEstimator built (looked for {0}/x86_64-unknown-linux-gnu/release/libEmbForceEstimator.so, {0}/release/libEmbForceEstimator.so, {0}/x86_64-pc-windows-gnu/release/EmbForceEstimator.dll); run ./build-fmu or give --library PLATFORM=PATH",
                t.display()
            )
        );
        let put = |path: &str| {
            let path = t.join(path);
            fs::create_dir_all(path.parent().unwrap()).unwrap();
            fs::write(&path, "lib").unwrap();
            path
        };
        let native = put("release/libEmbForceEstimator.so");
        assert_eq!(
            built_libraries::<EstimatorFmu>(t).unwrap(),
            [(Platform::Linux64, native)]
        );
        let zig = put("x86_64-unknown-linux-gnu/release/libEmbForceEstimator.so");
        let dll = put("x86_64-pc-windows-gnu/release/EmbForceEstimator.dll");
        assert_eq!(
            built_libraries::<EstimatorFmu>(t).unwrap(),
            [(Platform::Linux64, zig), (Platform::Win64, dll)]
        );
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
