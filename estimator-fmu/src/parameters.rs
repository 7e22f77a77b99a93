//! The parameter file: a flat JSON object of the estimator FMU's parameter names (as in its
//! modelDescription.xml) to numbers, Real and Integer, e.g. `{"stiffness_a3": 1.27,
//! "estimator_mode": 1}`.
//! The FMU reads it from `resources/parameters.json` at instantiation; it also works as fmpy
//! `start_values`. A name left out keeps its documented default
//! ([`EstimatorParams::DOCUMENTED`]).

use std::fmt;
use std::fs;
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use emb_force::estimator::{Bound, EstimatorParams, Num, ParamError};
use fmi2::{Causality, Kind, Model};
use serde::de::{Deserializer, MapAccess, Visitor};
use serde_json::Value;

use crate::EstimatorFmu;

/// Why a parameter file was refused. Every message is one line starting with the file (or the
/// origin given to [`from_json`]).
#[derive(Debug, thiserror::Error)]
pub enum ParametersError {
    /// The file could not be read or written.
    #[error("{}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    /// The text is not a JSON object.
    #[error("{origin}")]
    Json {
        origin: String,
        #[source]
        source: serde_json::Error,
    },
    /// A name that is no parameter of the estimator FMU.
    #[error(
        "{origin}: unknown parameter '{name}'; {}",
        match suggestion {
            Some(s) => format!("did you mean '{s}'?"),
            None => format!("the parameters are {}", names().collect::<Vec<_>>().join(", ")),
        }
    )]
    UnknownName {
        origin: String,
        name: String,
        suggestion: Option<String>,
    },
    /// A name given twice.
    #[error("{origin}: parameter '{name}' is given twice")]
    Duplicate { origin: String, name: String },
    /// A value that is not a number, e.g. the nested objects of `EstimatorParams`' own JSON.
    #[error(
        "{origin}: '{name}' is {value}, not a number (a parameter file is one flat object of the FMU's parameter names to numbers, e.g. \"stiffness_a3\": 1.27)"
    )]
    NotANumber {
        origin: String,
        name: String,
        value: String,
    },
    /// A fractional value of an Integer parameter.
    #[error("{origin}: {name} = {} must be an integer", Num(*value))]
    NotAnInteger {
        origin: String,
        name: String,
        value: f64,
    },
    /// A value outside the variable's `[min, max]` of modelDescription.xml.
    #[error("{origin}: {name} = {} must be {}", Num(*value), Bound(*min, *max))]
    Bound {
        origin: String,
        name: String,
        value: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    /// The parameters together fail [`EstimatorParams::validate`].
    #[error("{origin}")]
    Invalid {
        origin: String,
        #[source]
        source: ParamError,
    },
}

/// A parameter of the table: value reference, name, bounds and accessors. An Integer's value
/// passes through f64 (exact for every i32).
struct Parameter {
    value_reference: u32,
    name: &'static str,
    min: Option<f64>,
    max: Option<f64>,
    access: Access,
}

enum Access {
    Real(fn(&EstimatorFmu) -> f64, fn(&mut EstimatorFmu, f64)),
    Integer(fn(&EstimatorFmu) -> i32, fn(&mut EstimatorFmu, i32)),
}

/// The parameters of the variable table, Real and Integer, in value-reference order.
fn parameters() -> Vec<Parameter> {
    let mut all: Vec<Parameter> = EstimatorFmu::VARIABLES
        .iter()
        .filter(|v| v.causality == Causality::Parameter)
        .filter_map(|v| {
            let (min, max, access) = match v.kind {
                Kind::Real {
                    min,
                    max,
                    get,
                    set: Some(set),
                    ..
                } => (min, max, Access::Real(get, set)),
                Kind::Integer {
                    min,
                    max,
                    get,
                    set: Some(set),
                } => (
                    min.map(f64::from),
                    max.map(f64::from),
                    Access::Integer(get, set),
                ),
                _ => return None,
            };
            Some(Parameter {
                value_reference: v.value_reference,
                name: v.name,
                min,
                max,
                access,
            })
        })
        .collect();
    all.sort_by_key(|p| p.value_reference);
    all
}

/// The parameter names, in value-reference order.
pub fn names() -> impl Iterator<Item = &'static str> {
    parameters().into_iter().map(|p| p.name)
}

/// The known name closest to `name` by edit distance, if close enough to be a typo.
fn suggestion(name: &str) -> Option<String> {
    let (distance, best) = names()
        .map(|known| (strsim::levenshtein(name, known), known))
        .min()?;
    (distance <= (name.chars().count() / 3).max(2)).then(|| best.to_owned())
}

/// The members of a JSON object in file order, duplicates kept (serde_json's map would sort
/// them and keep the last of a duplicate).
struct Members(Vec<(String, Value)>);

impl<'de> serde::Deserialize<'de> for Members {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct MembersVisitor;
        impl<'de> Visitor<'de> for MembersVisitor {
            type Value = Members;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a JSON object of parameter names to numbers")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Members, A::Error> {
                let mut members = Vec::new();
                while let Some(member) = map.next_entry()? {
                    members.push(member);
                }
                Ok(Members(members))
            }
        }
        deserializer.deserialize_map(MembersVisitor)
    }
}

/// The parameters of a parameter file's text: the documented defaults with every parameter of
/// the file set. `origin` (the file name) starts every error message.
///
/// # Errors
/// Text that is no JSON object, an unknown or repeated name, a value that is no number or
/// outside the variable's bounds, or parameters that fail [`EstimatorParams::validate`].
pub fn from_json(text: &str, origin: &str) -> Result<EstimatorParams, ParametersError> {
    let Members(members) = serde_json::from_str(text).map_err(|source| ParametersError::Json {
        origin: origin.to_owned(),
        source,
    })?;
    let table = parameters();
    let mut model = EstimatorFmu::new(&EstimatorParams::DOCUMENTED);
    for (i, (name, value)) in members.iter().enumerate() {
        let not_a_number = || ParametersError::NotANumber {
            origin: origin.to_owned(),
            name: name.clone(),
            value: value.to_string(),
        };
        // An object is likely the nested JSON of `EstimatorParams`: say what the file must be.
        if value.is_object() {
            return Err(not_a_number());
        }
        let Some(p) = table.iter().find(|p| p.name == name) else {
            return Err(ParametersError::UnknownName {
                origin: origin.to_owned(),
                name: name.clone(),
                suggestion: suggestion(name),
            });
        };
        if members[..i].iter().any(|(n, _)| n == name) {
            return Err(ParametersError::Duplicate {
                origin: origin.to_owned(),
                name: name.clone(),
            });
        }
        let Some(x) = value.as_f64() else {
            return Err(not_a_number());
        };
        if matches!(p.access, Access::Integer(..)) && x.fract() != 0.0 {
            return Err(ParametersError::NotAnInteger {
                origin: origin.to_owned(),
                name: name.clone(),
                value: x,
            });
        }
        if !x.is_finite() || p.min.is_some_and(|m| x < m) || p.max.is_some_and(|m| x > m) {
            return Err(ParametersError::Bound {
                origin: origin.to_owned(),
                name: name.clone(),
                value: x,
                min: p.min,
                max: p.max,
            });
        }
        match p.access {
            Access::Real(_, set) => set(&mut model, x),
            // Within the bounds, so within i32.
            Access::Integer(_, set) => set(&mut model, x as i32),
        }
    }
    let params = *model.params();
    params
        .validate()
        .map_err(|source| ParametersError::Invalid {
            origin: origin.to_owned(),
            source,
        })?;
    Ok(params)
}

/// The parameter file of `p`: every parameter in value-reference order, numbers in shortest
/// round-trip form, pretty-printed, ending in a newline. `p` should be valid: a non-finite
/// number would be written as `null`.
pub fn to_json(p: &EstimatorParams) -> String {
    let model = EstimatorFmu::new(p);
    let members: Vec<String> = parameters()
        .iter()
        .map(|p| {
            let name = serde_json::to_string(p.name).expect("a name serializes");
            let value = match p.access {
                Access::Real(get, _) => serde_json::to_string(&get(&model)),
                Access::Integer(get, _) => serde_json::to_string(&get(&model)),
            }
            .expect("a number serializes");
            format!("  {name}: {value}")
        })
        .collect();
    format!("{{\n{}\n}}\n", members.join(",\n"))
}

/// Reads and checks the parameter file `path` ([`from_json`]).
///
/// # Errors
/// [`ParametersError::Io`] if it cannot be read, else those of [`from_json`], naming `path`.
pub fn read(path: &Path) -> Result<EstimatorParams, ParametersError> {
    let text = fs::read_to_string(path).map_err(|source| ParametersError::Io {
        path: path.to_owned(),
        source,
    })?;
    from_json(&text, &path.display().to_string())
}

/// Writes the parameter file [`to_json`] of `p` to `path` atomically: into a temporary file
/// beside it, then renamed, so that a reader never sees half a file.
///
/// # Errors
/// [`ParametersError::Io`] naming `path`.
pub fn write(path: &Path, p: &EstimatorParams) -> Result<(), ParametersError> {
    let io = |source| ParametersError::Io {
        path: path.to_owned(),
        source,
    };
    let name = path
        .file_name()
        .ok_or_else(|| io(io::Error::new(io::ErrorKind::InvalidInput, "no file name")))?;
    let tmp = path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let written = fs::File::create(&tmp).and_then(|mut file| {
        file.write_all(to_json(p).as_bytes())?;
        file.sync_all()
    });
    match written.and_then(|()| fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(io(e))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ORIGIN: &str = "p.json";

    /// The error and its causes, as the binaries and the FMU's log print them.
    fn chain(e: &ParametersError) -> String {
        fmi2::Chain(e).to_string()
    }

    fn refused(text: &str) -> String {
        chain(&from_json(text, ORIGIN).unwrap_err())
    }

    #[test]
    fn round_trips_bit_exactly_in_value_reference_order() {
        let mut p = EstimatorParams::DOCUMENTED;
        p.process_noise = 2.1122064901828042e-4;
        p.stiffness.a1 = 147.770736939896;
        p.torque_balance.inertia = 4.6e-6;
        let text = to_json(&p);
        assert!(
            text.starts_with("{\n  \"stiffness_a3\": 1.27,\n  \"stiffness_a2\": 1.36,\n"),
            "{text}"
        );
        assert!(text.ends_with("  \"recovery_time\": 0.05\n}\n"), "{text}");
        assert!(text.contains("\n  \"estimator_mode\": 0,\n"), "{text}");
        assert!(text.contains("\n  \"fault_detection\": 1,\n"), "{text}");
        assert_eq!(text.lines().count(), 2 + 19 + 10 + 9);
        let back = from_json(&text, ORIGIN).unwrap();
        assert_eq!(back, p);
        assert_eq!(back.process_noise.to_bits(), p.process_noise.to_bits());
    }

    #[test]
    fn a_partial_file_keeps_the_documented_defaults() {
        let p = from_json(r#"{"contact_angle": 16.37, "process_noise": 2e-4}"#, ORIGIN).unwrap();
        assert_eq!(
            p,
            EstimatorParams {
                stiffness: emb_force::stiffness::StiffnessParams {
                    contact_angle: 16.37,
                    ..EstimatorParams::DOCUMENTED.stiffness
                },
                process_noise: 2e-4,
                ..EstimatorParams::DOCUMENTED
            }
        );
        assert_eq!(
            from_json("{}", ORIGIN).unwrap(),
            EstimatorParams::DOCUMENTED
        );
        assert_eq!(
            from_json(r#"{"standstill_speed": 40}"#, ORIGIN)
                .unwrap()
                .torque_balance
                .standstill_speed,
            40.0
        );
    }

    #[test]
    fn errors_name_the_file_the_parameter_and_the_value() {
        assert_eq!(
            refused(r#"{"proces_noise": 1e-4}"#),
            "p.json: unknown parameter 'proces_noise'; did you mean 'process_noise'?"
        );
        assert!(refused(r#"{"brake": 1}"#).starts_with(
            "p.json: unknown parameter 'brake'; the parameters are stiffness_a3, stiffness_a2,"
        ));
        assert_eq!(
            refused(r#"{"measurement_noise": 0}"#),
            "p.json: measurement_noise = 0 must be > 0"
        );
        assert_eq!(
            refused(r#"{"process_noise": -1e-3}"#),
            "p.json: process_noise = -1e-3 must be >= 0"
        );
        assert_eq!(
            refused(r#"{"stiffness_a0": 1.0}"#),
            "p.json: stiffness_a0 = 1 must be in [0, 0.9999]"
        );
        assert_eq!(
            refused(r#"{"angle_limit": 16}"#),
            "p.json: angle_limit = 16 must be > contact_angle = 16.375"
        );
        assert_eq!(
            refused(r#"{"inertia": "4.6e-6"}"#),
            "p.json: 'inertia' is \"4.6e-6\", not a number (a parameter file is one flat object of the FMU's parameter names to numbers, e.g. \"stiffness_a3\": 1.27)"
        );
        assert!(refused(r#"{"stiffness": {"a3": 1.27}}"#)
            .starts_with("p.json: 'stiffness' is {\"a3\":1.27}, not a number"));
        assert_eq!(
            refused(r#"{"stifness_a3": 1.27}"#),
            "p.json: unknown parameter 'stifness_a3'; did you mean 'stiffness_a3'?"
        );
        assert_eq!(
            refused(r#"{"fault_detection": 2}"#),
            "p.json: fault_detection = 2 must be in [0, 1]"
        );
        assert_eq!(
            refused(r#"{"estimator_mode": 0.5}"#),
            "p.json: estimator_mode = 0.5 must be an integer"
        );
        assert_eq!(
            from_json(r#"{"estimator_mode": 1, "fault_detection": 0}"#, ORIGIN)
                .map(|p| (p.adaptive.estimator_mode, p.fault.detection))
                .unwrap(),
            (1, 0)
        );
        assert_eq!(
            refused(r#"{"inertia": 1e-6, "inertia": 2e-6}"#),
            "p.json: parameter 'inertia' is given twice"
        );
        assert!(
            refused("[1, 2]").starts_with("p.json: invalid type: sequence, expected a JSON object")
        );
        assert!(
            refused("{\"inertia\": 1e999}").starts_with("p.json: number out of range at line 1")
        );
        assert!(refused("{\"inertia\": 1").starts_with("p.json: EOF while parsing"));
    }

    #[test]
    fn write_is_atomic_and_read_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.json");
        let mut p = EstimatorParams::DOCUMENTED;
        p.measurement_noise = 5.390479656943713e-3;
        write(&path, &p).unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), to_json(&p));
        assert_eq!(read(&path).unwrap(), p);
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        let missing = dir.path().join("missing.json");
        let err = read(&missing).unwrap_err();
        assert_eq!(err.to_string(), missing.display().to_string());
        assert!(chain(&err).starts_with(&format!("{}: ", missing.display())));
        let err = write(&dir.path().join("no/such/dir.json"), &p).unwrap_err();
        assert!(matches!(err, ParametersError::Io { .. }), "{err}");
    }
}
