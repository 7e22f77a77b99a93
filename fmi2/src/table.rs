//! Facts derived from a model's variable table: lookup, its GUID and its consistency.

use std::fmt::Write;

use crate::{Causality, Kind, Model, Variability, Variable};

/// The variable with value reference `vr`.
pub fn find<M: Model>(vr: u32) -> Option<&'static Variable<M>> {
    M::VARIABLES.iter().find(|v| v.value_reference == vr)
}

/// The GUID of the model's default start values: [`guid_of`] `M::default()`.
pub fn guid<M: Model>() -> String {
    guid_of(&M::default())
}

/// The GUID of `M` starting as `start`: a hash of its identity and of every variable's
/// declaration, the start values read from `start` included, so that the XML and the binary
/// agree whenever they start from the same values, and any change of the table or of a start
/// value gives a new GUID.
pub fn guid_of<M: Model>(start: &M) -> String {
    let mut text = format!(
        "{}|{}|{}",
        M::INFO.model_identifier,
        M::INFO.version,
        M::INFO.state_version
    );
    for v in M::VARIABLES {
        let _ = write!(
            text,
            "|{}:{}:{:?}:{:?}:{:?}",
            v.name,
            v.value_reference,
            v.causality,
            v.variability,
            start_value(v, start)
        );
        let _ = match &v.kind {
            Kind::Real { unit, min, max, .. } => {
                write!(
                    text,
                    ":R:{unit}:{:?}:{:?}",
                    min.map(f64::to_bits),
                    max.map(f64::to_bits)
                )
            }
            Kind::Integer { min, max, .. } => write!(text, ":I:{min:?}:{max:?}"),
            Kind::Boolean { .. } => write!(text, ":B"),
        };
    }
    let a = fnv1a64(text.as_bytes(), 0xcbf2_9ce4_8422_2325);
    let b = fnv1a64(text.as_bytes(), 0x6c62_272e_07bb_0142);
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

fn fnv1a64(bytes: &[u8], offset: u64) -> u64 {
    bytes.iter().fold(offset, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The `[min, max]` of a variable as a condition: `in [a, b]`, `>= a`, `<= b`, and `> 0` for a
/// Real `min` of `f64::MIN_POSITIVE` ([`crate::bounds::POSITIVE`]).
pub struct Bounds<'a, M>(pub &'a Kind<M>);

impl<M> std::fmt::Display for Bounds<'_, M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (min, max) = match *self.0 {
            Kind::Real { min, max, .. } => (min, max),
            Kind::Integer { min, max, .. } => (min.map(f64::from), max.map(f64::from)),
            Kind::Boolean { .. } => (None, None),
        };
        let positive = min == Some(f64::MIN_POSITIVE);
        match (min, max) {
            (_, None) if positive => f.write_str("> 0"),
            (Some(min), None) => write!(f, ">= {min}"),
            (None, Some(max)) => write!(f, "<= {max}"),
            (_, Some(max)) if positive => write!(f, "in (0, {max}]"),
            (Some(min), Some(max)) => write!(f, "in [{min}, {max}]"),
            (None, None) => f.write_str("finite"),
        }
    }
}

/// A start value, exactly as the XML writes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

/// The start value of a settable variable (parameters and inputs): its value in the start
/// model `start`. Outputs have none (`initial="calculated"`).
pub fn start_value<M: Model>(v: &Variable<M>, start: &M) -> Option<Start> {
    match v.kind {
        Kind::Real {
            get, set: Some(_), ..
        } => Some(Start::Real(get(start))),
        Kind::Integer {
            get, set: Some(_), ..
        } => Some(Start::Integer(get(start))),
        Kind::Boolean {
            get, set: Some(_), ..
        } => Some(Start::Boolean(get(start))),
        _ => None,
    }
}

/// A broken rule of a variable table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("{name}: name or value reference {value_reference} declared twice")]
    Duplicate {
        name: &'static str,
        value_reference: u32,
    },
    #[error("{0}: parameters and inputs need a setter, outputs none")]
    Setter(&'static str),
    #[error("{name}: start value {start} is not finite or outside [{min:?}, {max:?}]")]
    Start {
        name: &'static str,
        start: f64,
        min: Option<f64>,
        max: Option<f64>,
    },
    #[error("{name}: variability {variability:?} does not fit causality {causality:?}")]
    Variability {
        name: &'static str,
        variability: Variability,
        causality: Causality,
    },
}

/// [`validate_for`] the default start values `M::default()`.
pub fn validate<M: Model>() -> Result<(), TableError> {
    validate_for(&M::default())
}

/// Checks the rules the glue and the XML rely on: unique names and value references, a setter
/// exactly for parameters and inputs, parameter start values (read from `start`) finite and
/// within their bounds, variability fitting causality.
pub fn validate_for<M: Model>(start: &M) -> Result<(), TableError> {
    let vars = M::VARIABLES;
    for (i, v) in vars.iter().enumerate() {
        if vars[..i]
            .iter()
            .any(|w| w.name == v.name || w.value_reference == v.value_reference)
        {
            return Err(TableError::Duplicate {
                name: v.name,
                value_reference: v.value_reference,
            });
        }
        let settable = matches!(v.causality, Causality::Parameter | Causality::Input);
        let has_set = match &v.kind {
            Kind::Real { set, .. } => set.is_some(),
            Kind::Integer { set, .. } => set.is_some(),
            Kind::Boolean { set, .. } => set.is_some(),
        };
        if has_set != settable {
            return Err(TableError::Setter(v.name));
        }
        if let (Some(Start::Real(s)), Kind::Real { min, max, .. }) =
            (start_value(v, start), &v.kind)
        {
            let below = min.is_some_and(|m| s < m);
            let above = max.is_some_and(|m| s > m);
            if (v.causality == Causality::Parameter && !s.is_finite()) || below || above {
                return Err(TableError::Start {
                    name: v.name,
                    start: s,
                    min: *min,
                    max: *max,
                });
            }
        }
        let variability_ok = match v.causality {
            Causality::Parameter => {
                matches!(v.variability, Variability::Fixed | Variability::Tunable)
            }
            Causality::Input | Causality::Output => matches!(
                v.variability,
                Variability::Discrete | Variability::Continuous
            ),
        };
        if !variability_ok {
            return Err(TableError::Variability {
                name: v.name,
                variability: v.variability,
                causality: v.causality,
            });
        }
    }
    Ok(())
}

/// Name and value reference of every output of `M`, in table order. Meant for a `const`, where
/// a table with other than `N` outputs fails the build.
pub const fn outputs<M: Model, const N: usize>() -> [(&'static str, u32); N] {
    select::<M, N>(false)
}

/// The value references of the Real outputs of `M`, in table order; as [`outputs`].
pub const fn real_outputs<M: Model, const N: usize>() -> [u32; N] {
    let selected = select::<M, N>(true);
    let mut vrs = [0; N];
    let mut i = 0;
    while i < N {
        vrs[i] = selected[i].1;
        i += 1;
    }
    vrs
}

const fn select<M: Model, const N: usize>(real_only: bool) -> [(&'static str, u32); N] {
    let mut out = [("", 0); N];
    let (mut n, mut i) = (0, 0);
    while i < M::VARIABLES.len() {
        let v = &M::VARIABLES[i];
        let real = matches!(v.kind, Kind::Real { .. });
        if matches!(v.causality, Causality::Output) && (real || !real_only) {
            assert!(n < N, "the table has more outputs than declared");
            out[n] = (v.name, v.value_reference);
            n += 1;
        }
        i += 1;
    }
    assert!(n == N, "the table has fewer outputs than declared");
    out
}
