//! PMSM q-axis electrical dynamics and torque.
//!
//! Eq. (1) with field-oriented control (i_d = 0, so psi_d = phi) reduces to the q-axis equation
//! L di_q/dt = v_q - R i_q - ke*omega, where the rotational EMF omega_r*phi is written on the
//! mechanical speed through Eq. (4). The air-gap torque is Eq. (3), T_m = km*i_q, plus a
//! position-periodic cogging ripple (Section II.C).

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
    pub(crate) fn new(p: &PlantParams, dt: f64) -> Self {
        let x = p.resistance * dt / p.inductance;
        if p.resistance > 0.0 && x.is_finite() {
            let decay = (-x).exp();
            Self {
                decay,
                gain: -(-x).exp_m1() / p.resistance,
            }
        } else {
            Self {
                decay: 1.0,
                gain: dt / p.inductance,
            }
        }
    }

    /// q-axis current after one step with v_q and omega held (exact for the linear Eq. (1)).
    pub(crate) fn current_step(&self, p: &PlantParams, i_q: f64, v_q: f64, omega: f64) -> f64 {
        let v_net = v_q - p.ke * omega;
        self.decay * i_q + self.gain * v_net
    }
}

/// Electromagnetic torque of Eq. (3), T_m = km * i_q.
pub(crate) fn torque(p: &PlantParams, i_q: f64) -> f64 {
    p.km * i_q
}

/// Cogging torque, periodic in the rotor angle: A * sin(N * theta).
pub(crate) fn cogging(p: &PlantParams, theta: f64) -> f64 {
    p.cogging_amplitude * (p.cogging_periods * theta).sin()
}
