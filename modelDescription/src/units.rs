//! SI decomposition of the unit names the models use, for `UnitDefinitions`.

use crate::schema::{BaseUnit, Unit};
use crate::Error;

/// Exponents of kg, m, s, A, rad, K (and the offset of degC) for a unit name.
pub fn unit(name: &str) -> Result<Unit, Error> {
    let (kg, m, s, a, rad, k) = match name {
        "rad" => (0, 0, 0, 0, 1, 0),
        "rad/s" => (0, 0, -1, 0, 1, 0),
        "rad/s2" => (0, 0, -2, 0, 1, 0),
        "s" => (0, 0, 1, 0, 0, 0),
        "m" => (0, 1, 0, 0, 0, 0),
        "A" => (0, 0, 0, 1, 0, 0),
        "V" => (1, 2, -3, -1, 0, 0),
        "Ohm" => (1, 2, -3, -2, 0, 0),
        "H" => (1, 2, -2, -2, 0, 0),
        "N" => (1, 1, -2, 0, 0, 0),
        "N2" => (2, 2, -4, 0, 0, 0),
        "N/m" => (1, 0, -2, 0, 0, 0),
        "N/m3" => (1, -2, -2, 0, 0, 0),
        "N/rad" => (1, 1, -2, 0, -1, 0),
        "N/rad2" => (1, 1, -2, 0, -2, 0),
        "N/rad3" => (1, 1, -2, 0, -3, 0),
        "N.m" => (1, 2, -2, 0, 0, 0),
        "N.m/A" => (1, 2, -2, -1, 0, 0),
        "N.m.s/rad" => (1, 2, -1, 0, -1, 0),
        "kg.m2" => (1, 2, 0, 0, 0, 0),
        "V/A" => (1, 2, -3, -2, 0, 0),
        "V.s/A" => (1, 2, -2, -2, 0, 0),
        "A/(rad/s)" => (0, 0, 1, 1, -1, 0),
        "(rad/s)/N" => (-1, -1, 1, 0, 1, 0),
        "1/s" => (0, 0, -1, 0, 0, 0),
        "V.s/rad" => (1, 2, -2, -1, -1, 0),
        "(rad/s)/(N.s)" => (-1, -1, 0, 0, 1, 0),
        "A/rad" => (0, 0, 0, 1, -1, 0),
        "A/s" => (0, 0, -1, 1, 0, 0),
        "m/s" => (0, 1, -1, 0, 0, 0),
        "m/J" => (-1, -1, 2, 0, 0, 0),
        "degC" => (0, 0, 0, 0, 0, 1),
        "1/K" => (0, 0, 0, 0, 0, -1),
        "A/K" => (0, 0, 0, 1, 0, -1),
        "m/K" => (0, 1, 0, 0, 0, -1),
        "J/K" => (1, 2, -2, 0, 0, -1),
        "K/W" => (-1, -2, 3, 0, 0, 1),
        _ => return Err(Error::Unit(name.into())),
    };
    let nz = |e: i32| (e != 0).then_some(e);
    Ok(Unit {
        name: name.into(),
        base_unit: Some(BaseUnit {
            kg: nz(kg),
            m: nz(m),
            s: nz(s),
            a: nz(a),
            rad: nz(rad),
            k: nz(k),
            offset: (name == "degC").then_some(273.15),
        }),
    })
}
