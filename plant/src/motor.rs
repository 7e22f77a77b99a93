//! PMSM q-axis electrical dynamics and torque.
//!
//! Eq. (1) with field-oriented control (i_d = 0, so psi_d = phi) reduces to the q-axis equation
//! L di_q/dt = v_q - R i_q - ke*omega, where the rotational EMF omega_r*phi is written on the
//! mechanical speed through Eq. (4). The air-gap torque is Eq. (3), T_m = km*i_q, plus a
//! position-periodic cogging ripple (Section II.C). R, km and ke are those of the winding
//! temperature ([`crate::drift`]).

use crate::params::PlantParams;
use serde::{Deserialize, Serialize};

/// Step constants of the exact zero-order-hold solution of the q-axis equation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Motor {
    /// exp(-R dt / L): current decay over one step.
    decay: f64,
    /// (1 - decay) / R: current gain of the net voltage over one step (dt/L when R = 0).
    gain: f64,
}

impl Motor {
    /// Step constants for the winding resistance `resistance` \[ohm\].
    pub(crate) fn new(p: &PlantParams, resistance: f64, dt: f64) -> Self {
        let x = resistance * dt / p.inductance;
        if resistance > 0.0 && x.is_finite() {
            Self {
                decay: libm::exp(-x),
                gain: -libm::expm1(-x) / resistance,
            }
        } else {
            Self {
                decay: 1.0,
                gain: dt / p.inductance,
            }
        }
    }

    /// q-axis current after one step with v_q and omega held (exact for the linear Eq. (1)),
    /// back-EMF constant `ke`.
    #[inline]
    pub(crate) fn current_step(&self, ke: f64, i_q: f64, v_q: f64, omega: f64) -> f64 {
        self.decay * i_q + self.gain * (v_q - ke * omega)
    }
}
