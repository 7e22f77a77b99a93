//! Dynamic stiffness model, Eq. (14) of the method: the clamping force from the motor angle,
//! a cubic characteristic curve with first-order dynamics, Eq. (11)-(13) discretised.
//!
//! The constants of Eq. (14) hold for one sample period `Ts` (the estimator's
//! `sample_period`, the period they were identified at). Their continuous-time content is the
//! time constant of Eq. (11)-(13), `tau = -Ts / ln(a0)`, and the static curve
//! `Lambda_i = alpha_i / (1 - a0)`; [`StiffnessParams::at_step`] discretises that for any step.

use serde::{Deserialize, Serialize};

/// Constants of Eq. (14) and the contact point that precedes it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StiffnessParams {
    /// alpha_3 of Eq. (14) [N/rad^3].
    pub a3: f64,
    /// alpha_2 of Eq. (14) [N/rad^2].
    pub a2: f64,
    /// alpha_1 of Eq. (14) [N/rad].
    pub a1: f64,
    /// alpha_0 of Eq. (14) [1]: the pole of the first-order dynamics, tau/(tau + Ts) of Eq. (11).
    pub a0: f64,
    /// Motor angle at which the pads touch the disc [rad]. Eq. (14) is written for the angle
    /// past contact: inside the air gap there is no force, so `th = max(angle - contact, 0)`.
    pub contact_angle: f64,
}

impl StiffnessParams {
    /// The angle of Eq. (14): motor angle past the contact point.
    #[inline]
    pub fn compression_angle(&self, motor_angle: f64) -> f64 {
        (motor_angle - self.contact_angle).max(0.0)
    }

    /// `B*u` of Eq. (20): the input part of Eq. (14), `a3*th^3 + a2*th^2 + a1*th`.
    #[inline]
    pub fn input_force(&self, motor_angle: f64) -> f64 {
        let th = self.compression_angle(motor_angle);
        ((self.a3 * th + self.a2) * th + self.a1) * th
    }

    /// The slope of [`StiffnessParams::input_force`] over the motor angle [N/rad].
    #[inline]
    pub fn input_slope(&self, motor_angle: f64) -> f64 {
        if motor_angle <= self.contact_angle {
            return 0.0;
        }
        let th = motor_angle - self.contact_angle;
        (3.0 * self.a3 * th + 2.0 * self.a2) * th + self.a1
    }

    /// Eq. (14): `F(k) = a3*th^3 + a2*th^2 + a1*th + a0*F(k-1)`.
    #[inline]
    pub fn force(&self, motor_angle: f64, previous_force: f64) -> f64 {
        self.input_force(motor_angle) + self.a0 * previous_force
    }

    /// Eq. (14) for a step of `step_ratio = h / Ts` reference periods: the lag of Eq. (11)
    /// discretised exactly for the step, `a0(h) = exp(-h/tau) = a0^(h/Ts)`, and the curve
    /// scaled by `(1 - a0(h)) / (1 - a0)` so that its static gain `Lambda_i` stays. At
    /// `h = Ts` this is `self` itself; with `a0 = 0` (no lag) it is `self` at any step.
    pub fn at_step(&self, step_ratio: f64) -> StiffnessParams {
        if self.a0 == 0.0 {
            return *self;
        }
        let a0 = self.a0.powf(step_ratio);
        let gain = (1.0 - a0) / (1.0 - self.a0);
        StiffnessParams {
            a3: self.a3 * gain,
            a2: self.a2 * gain,
            a1: self.a1 * gain,
            a0,
            contact_angle: self.contact_angle,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: StiffnessParams = StiffnessParams {
        a3: 2.0,
        a2: -3.0,
        a1: 5.0,
        a0: 0.5,
        contact_angle: 10.0,
    };

    #[test]
    fn eq14_by_hand() {
        // th = 2: 2*8 - 3*4 + 5*2 = 14; plus 0.5*100.
        assert_eq!(P.input_force(12.0), 14.0);
        assert_eq!(P.force(12.0, 100.0), 64.0);
    }

    #[test]
    fn eq14_recursion_with_a_lag_is_the_first_order_system_of_eq11_at_every_step() {
        // Eq. (11) with the static curve of P: F' = (Lambda(th) - F)/tau, th held. Its exact
        // solution from 0 is Lambda (1 - exp(-t/tau)), which the recursion must hit at every
        // step size, since a0(h) = exp(-h/tau) is the exact discretisation for a held input.
        let ts = 2e-4;
        let tau = -ts / P.a0.ln();
        let lambda = P.input_force(12.0) / (1.0 - P.a0);
        for h in [5e-5, 2e-4, 1e-3, 2e-3] {
            let q = P.at_step(h / ts);
            let mut f = 0.0;
            for _ in 0..(4e-3 / h).round() as usize {
                f = q.force(12.0, f);
            }
            let exact = lambda * (1.0 - (-4e-3 / tau).exp());
            assert!(
                (f - exact).abs() < 1e-12 * lambda,
                "h = {h}: {f} vs {exact}"
            );
        }
        // At the reference period the constants are Eq. (14)'s own, bit for bit.
        assert_eq!(P.at_step(1.0), P);
        let no_lag = StiffnessParams { a0: 0.0, ..P };
        assert_eq!(no_lag.at_step(7.3), no_lag);
    }

    #[test]
    fn no_input_force_inside_the_air_gap() {
        assert_eq!(P.input_force(3.0), 0.0);
        assert_eq!(P.force(3.0, 10.0), 5.0);
    }
}
