//! Motor-side friction: Eq. (7) plus load-dependent gear/screw friction, with stick/slip.
//!
//! Sliding friction magnitude at speed omega and clamp force F:
//! `s * ( Tc + (Ts - Tc) exp(-|omega|/omega_s) + mu(dir) * F ) + s * Bv * |omega|`
//! (Eq. (7) plus a load term), where `s` is `friction_scale` and `mu` is the apply coefficient
//! when closing (omega > 0) and the smaller release coefficient when opening (omega < 0).
//! Sticking follows the Karnopp model: inside the speed band |omega| < `stick_speed_band` the
//! rotor is held (omega = 0) as long as the driving torque stays below the breakaway torque
//! `s * (Ts + mu * F)`; a rotor that friction alone would bring to rest within a step stops.

use crate::params::PlantParams;

/// Load-dependent friction coefficient for the direction of motion (or of the drive torque
/// at rest): `> 0` is applying (closing), otherwise releasing.
fn load_coeff(p: &PlantParams, direction: f64) -> f64 {
    if direction > 0.0 {
        p.load_friction_apply
    } else {
        p.load_friction_release
    }
}

/// Breakaway torque magnitude at rest for a drive torque of the given sign.
pub(crate) fn breakaway(p: &PlantParams, drive: f64, force: f64) -> f64 {
    p.friction_scale * (p.stiction_torque + load_coeff(p, drive) * force)
}

/// Speed after one step of J domega/dt = drive - T_f, and the friction torque that acted.
///
/// `drive` is every torque except friction (motor, cogging, minus load torque of Eq. (6)).
/// The viscous term is taken implicitly, the Stribeck/Coulomb/load terms at the start speed.
pub(crate) fn speed_step(
    p: &PlantParams,
    omega: f64,
    drive: f64,
    force: f64,
    dt: f64,
) -> (f64, f64) {
    let s = p.friction_scale;
    if omega.abs() < p.stick_speed_band {
        let t_break = breakaway(p, drive, force);
        if drive.abs() <= t_break {
            // Karnopp stick: friction balances the drive, the rotor is held.
            return (0.0, drive);
        }
        // Breakaway: friction at its static value, opposing the drive.
        let t_f = t_break.copysign(drive);
        return (omega + dt * (drive - t_f) / p.inertia, t_f);
    }
    let dir = omega.signum();
    let stribeck = p.coulomb_torque
        + (p.stiction_torque - p.coulomb_torque) * (-omega.abs() / p.stribeck_speed).exp();
    let t_dry = s * (stribeck + load_coeff(p, dir) * force) * dir;
    let bv = s * p.viscous_coeff;
    let next = (p.inertia * omega + dt * (drive - t_dry)) / (p.inertia + dt * bv);
    if next * omega < 0.0 {
        // Reversal within the step: the rotor comes to rest and the stick test decides next.
        (0.0, drive + p.inertia * omega / dt)
    } else {
        (next, t_dry + bv * next)
    }
}
