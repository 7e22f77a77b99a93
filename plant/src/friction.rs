//! Motor-side friction: Eq. (7) plus load-dependent gear/screw friction, with stick/slip.
//!
//! Sliding friction magnitude at speed omega and clamp force F:
//! `Tc + (Ts - Tc) exp(-|omega|/omega_s) + c(dir) * F + Bv * |omega|` (Eq. (7) plus a load
//! term). The load coefficient follows the screw's efficiencies
//! ([`PlantParams::load_friction`]): gamma*(1/eta - 1) while the motor drives the load
//! (closing, omega > 0) and gamma*(1 - eta') while the load drives the motor (opening). The
//! grease terms Tc, Ts and Bv follow the winding temperature ([`crate::drift`]); every term
//! is multiplied by `friction_scale`.
//! Sticking follows the Karnopp model: inside the speed band |omega| < `stick_speed_band` the
//! rotor is held (omega = 0) as long as the driving torque stays below the breakaway torque
//! `Ts + c * F`; a rotor that friction alone would bring to rest within a step stops.

use crate::drift::Friction;
use crate::params::PlantParams;

/// Load-dependent friction coefficient for the direction of motion (or of the drive torque
/// at rest): `> 0` is applying (closing), otherwise releasing.
fn load_coeff(f: &Friction, direction: f64) -> f64 {
    if direction > 0.0 {
        f.load.0
    } else {
        f.load.1
    }
}

/// Speed after one step of J domega/dt = drive - T_f, and the friction torque that acted.
///
/// `drive` is every torque except friction (motor, cogging, minus load torque of Eq. (6)).
/// The viscous term is taken implicitly, the Stribeck/Coulomb/load terms at the start speed.
#[inline]
pub(crate) fn speed_step(
    p: &PlantParams,
    f: &Friction,
    omega: f64,
    drive: f64,
    force: f64,
    dt: f64,
) -> (f64, f64) {
    if omega.abs() < p.stick_speed_band {
        let t_break = f.stiction + load_coeff(f, drive) * force;
        if drive.abs() <= t_break {
            // Karnopp stick: friction balances the drive, the rotor is held.
            return (0.0, drive);
        }
        // Breakaway: friction at its static value, opposing the drive.
        let t_f = t_break.copysign(drive);
        return (omega + dt * (drive - t_f) / p.inertia, t_f);
    }
    let dir = omega.signum();
    let x = omega.abs() / p.stribeck_speed;
    // Beyond 50 Stribeck speeds the dip, below 2e-22 (Ts - Tc), is lost in the rounding of Tc.
    let stribeck = if x > 50.0 {
        f.coulomb
    } else {
        f.coulomb + (f.stiction - f.coulomb) * libm::exp(-x)
    };
    let t_dry = (stribeck + load_coeff(f, dir) * force) * dir;
    let next = (p.inertia * omega + dt * (drive - t_dry)) / (p.inertia + dt * f.viscous);
    if next * omega < 0.0 {
        // Reversal within the step: the rotor comes to rest and the stick test decides next.
        (0.0, drive + p.inertia * omega / dt)
    } else {
        (next, t_dry + f.viscous * next)
    }
}
