//! `modelDescription.xml` of an FMI 2.0 Co-Simulation FMU, generated from a model's variable
//! table (quick-xml + serde), and the check that an XML file and the table agree.

mod schema;
mod units;

use fmi2::table::{self, Start};
use fmi2::{Category, Causality, Kind, Model, Variability, Variable};

pub use schema::{FmiModelDescription, ScalarVariable};

/// Why a model description could not be made, read, or does not match the code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("variable table: {0}")]
    Table(#[from] table::TableError),
    #[error("unit {0:?} has no SI decomposition in model-description's unit table")]
    Unit(String),
    #[error("modelDescription.xml cannot be written: {0}")]
    Write(#[from] quick_xml::SeError),
    #[error("modelDescription.xml does not parse: {0}")]
    Parse(#[from] quick_xml::DeError),
    #[error("guid {xml} in the XML, {code} of the code with these start values")]
    Guid { xml: String, code: String },
    #[error("{xml} variables in the XML, {code} in the code")]
    VariableCount { xml: usize, code: usize },
    #[error("variable {} differs: XML {xml:?}, code {code:?}", code.name)]
    Variable {
        xml: Box<ScalarVariable>,
        code: Box<ScalarVariable>,
    },
    #[error("model attributes, capabilities, units or model structure differ from the code")]
    Attributes,
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Parameter => "parameter",
        Causality::Input => "input",
        Causality::Output => "output",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Discrete => "discrete",
        Variability::Continuous => "continuous",
    }
}

/// Shortest text that parses back to the same double.
fn real(x: f64) -> String {
    format!("{x:?}")
}

fn scalar_variable<M: Model>(v: &Variable<M>, start: &M) -> ScalarVariable {
    let start = table::start_value(v, start);
    let mut sv = ScalarVariable {
        name: v.name.into(),
        value_reference: v.value_reference,
        description: Some(v.description.into()).filter(|d: &String| !d.is_empty()),
        causality: causality(v.causality).into(),
        variability: variability(v.variability).into(),
        real: None,
        integer: None,
        boolean: None,
    };
    match &v.kind {
        Kind::Real { unit, min, max, .. } => {
            sv.real = Some(schema::RealType {
                unit: Some(unit.to_string()).filter(|u| !u.is_empty()),
                start: match start {
                    Some(Start::Real(s)) => Some(real(s)),
                    _ => None,
                },
                min: min.map(real),
                max: max.map(real),
            })
        }
        Kind::Integer { min, max, .. } => {
            sv.integer = Some(schema::IntegerType {
                start: match start {
                    Some(Start::Integer(s)) => Some(s.to_string()),
                    _ => None,
                },
                min: min.map(|m| m.to_string()),
                max: max.map(|m| m.to_string()),
            })
        }
        Kind::Boolean { .. } => {
            sv.boolean = Some(schema::BooleanType {
                start: match start {
                    Some(Start::Boolean(s)) => Some(s.to_string()),
                    _ => None,
                },
            })
        }
    }
    sv
}

/// The model description of `M` starting as `start` (its start values and GUID), as a data
/// structure.
pub fn describe_for<M: Model>(start: &M) -> Result<FmiModelDescription, Error> {
    table::validate_for(start)?;
    let info = M::INFO;
    let vars = M::VARIABLES;
    let mut unit_names: Vec<&str> = vars
        .iter()
        .filter_map(|v| match v.kind {
            Kind::Real { unit, .. } if !unit.is_empty() => Some(unit),
            _ => None,
        })
        .collect();
    unit_names.sort_unstable();
    unit_names.dedup();
    let units = unit_names
        .iter()
        .map(|u| units::unit(u))
        .collect::<Result<Vec<_>, _>>()?;
    // An output changes in fmi2DoStep only, never with an input set for the same time: it
    // depends on none of the inputs (no direct feedthrough, so no algebraic loop in a master's
    // graph). Its initial value depends on the parameters, so it keeps every known.
    let outputs = |dependencies: Option<&str>| -> Vec<schema::Unknown> {
        vars.iter()
            .enumerate()
            .filter(|(_, v)| v.causality == Causality::Output)
            .map(|(i, _)| schema::Unknown {
                index: i + 1,
                dependencies: dependencies.map(str::to_owned),
            })
            .collect()
    };
    Ok(FmiModelDescription {
        fmi_version: "2.0".into(),
        model_name: info.model_name.into(),
        guid: table::guid_of(start),
        description: Some(info.description.into()),
        version: Some(info.version.into()),
        generation_tool: Some(format!("model-description {}", env!("CARGO_PKG_VERSION"))),
        variable_naming_convention: Some("flat".into()),
        number_of_event_indicators: Some(0),
        co_simulation: schema::CoSimulation {
            model_identifier: info.model_identifier.into(),
            needs_execution_tool: false,
            can_handle_variable_communication_step_size: true,
            can_interpolate_inputs: false,
            max_output_derivative_order: 0,
            can_run_asynchronuously: false,
            can_be_instantiated_only_once_per_process: false,
            can_not_use_memory_management_functions: true,
            can_get_and_set_fmu_state: true,
            can_serialize_fmu_state: true,
            provides_directional_derivative: false,
        },
        unit_definitions: Some(schema::UnitDefinitions { units }),
        log_categories: Some(schema::LogCategories {
            categories: Category::ALL
                .iter()
                .map(|c| schema::LogCategory {
                    name: c.name().to_string_lossy().into_owned(),
                    description: Some(c.description().into()),
                })
                .collect(),
        }),
        default_experiment: Some(schema::DefaultExperiment {
            start_time: Some(real(info.default_experiment.start_time)),
            stop_time: Some(real(info.default_experiment.stop_time)),
            step_size: Some(real(info.default_experiment.step_size)),
        }),
        model_variables: schema::ModelVariables {
            variables: vars.iter().map(|v| scalar_variable(v, start)).collect(),
        },
        model_structure: schema::ModelStructure {
            outputs: Some(schema::Unknowns {
                unknowns: outputs(Some("")),
            }),
            initial_unknowns: Some(schema::Unknowns {
                unknowns: outputs(None),
            }),
        },
    })
}

/// `modelDescription.xml` of `M` starting as `start`.
pub fn generate_for<M: Model>(start: &M) -> Result<String, Error> {
    let md = describe_for(start)?;
    let mut body = String::new();
    let mut ser = quick_xml::se::Serializer::with_root(&mut body, Some("fmiModelDescription"))?;
    ser.indent(' ', 2);
    serde::Serialize::serialize(&md, ser)?;
    Ok(format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n{body}\n"
    ))
}

/// Reads a `modelDescription.xml`.
pub fn parse(xml: &str) -> Result<FmiModelDescription, Error> {
    Ok(quick_xml::de::from_str(xml)?)
}

/// Fails, naming the first difference, unless `xml` describes exactly the variables, GUID and
/// capabilities that the code of `M` declares, with the start values of `start`.
pub fn check_for<M: Model>(xml: &str, start: &M) -> Result<(), Error> {
    let found = parse(xml)?;
    let expected = describe_for(start)?;
    if found.guid != expected.guid {
        return Err(Error::Guid {
            xml: found.guid,
            code: expected.guid,
        });
    }
    let (f, e) = (
        &found.model_variables.variables,
        &expected.model_variables.variables,
    );
    if f.len() != e.len() {
        return Err(Error::VariableCount {
            xml: f.len(),
            code: e.len(),
        });
    }
    for (x, c) in f.iter().zip(e) {
        if x != c {
            return Err(Error::Variable {
                xml: Box::new(x.clone()),
                code: Box::new(c.clone()),
            });
        }
    }
    if found != expected {
        return Err(Error::Attributes);
    }
    Ok(())
}

/// `documentation/index.html`: the model's description, its variable table with the start
/// values of `start`, and `body_html` (the equations, written by the model).
pub fn documentation_for<M: Model>(start: &M, body_html: &str) -> Result<String, Error> {
    use quick_xml::escape::escape;
    let md = describe_for(start)?;
    let mut rows = String::new();
    for v in &md.model_variables.variables {
        let (unit, start) = match (&v.real, &v.integer, &v.boolean) {
            (Some(r), _, _) => (
                r.unit.clone().unwrap_or_default(),
                r.start.clone().unwrap_or_default(),
            ),
            (_, Some(i), _) => (String::new(), i.start.clone().unwrap_or_default()),
            (_, _, Some(b)) => (String::new(), b.start.clone().unwrap_or_default()),
            _ => (String::new(), String::new()),
        };
        rows.push_str(&format!(
            "<tr><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            escape(&v.name),
            v.value_reference,
            v.causality,
            v.variability,
            escape(&unit),
            escape(&start),
            escape(v.description.as_deref().unwrap_or_default()),
        ));
    }
    let name = escape(&md.model_name);
    Ok(format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{name}</title>\n\
         <style>body{{font-family:sans-serif;max-width:70em;margin:auto}}td,th{{border:1px solid #ccc;padding:2px 6px}}table{{border-collapse:collapse}}</style></head>\n\
         <body>\n<h1>{name}</h1>\n<p>{}</p>\n<p>FMI 2.0 Co-Simulation, GUID <code>{}</code>.</p>\n{body_html}\n\
         <h2>Variables</h2>\n<table>\n<tr><th>name</th><th>value reference</th><th>causality</th><th>variability</th><th>unit</th><th>start</th><th>description</th></tr>\n{rows}</table>\n</body>\n</html>\n",
        escape(md.description.as_deref().unwrap_or_default()),
        escape(&md.guid),
    ))
}

#[cfg(test)]
mod tests {
    #[test]
    fn doubles_are_written_to_round_trip() {
        for x in [2e-4, 0.1, 1.0 / 3.0, f64::MIN_POSITIVE, -1.5e300, 0.0] {
            assert_eq!(
                super::real(x).parse::<f64>().unwrap().to_bits(),
                x.to_bits()
            );
        }
    }
}
