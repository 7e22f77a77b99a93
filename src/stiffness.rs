//! Dynamic stiffness model, Eq. (14) of the method: the clamping force from the motor angle,
//! a cubic characteristic curve with first-order dynamics, Eq. (11)-(13) discretised.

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
    pub fn compression_angle(&self, motor_angle: f64) -> f64 {
        (motor_angle - self.contact_angle).max(0.0)
    }

    /// `B*u` of Eq. (20): the input part of Eq. (14), `a3*th^3 + a2*th^2 + a1*th`.
    pub fn input_force(&self, motor_angle: f64) -> f64 {
        let th = self.compression_angle(motor_angle);
        ((self.a3 * th + self.a2) * th + self.a1) * th
    }

    /// Eq. (14): `F(k) = a3*th^3 + a2*th^2 + a1*th + a0*F(k-1)`.
    pub fn force(&self, motor_angle: f64, previous_force: f64) -> f64 {
        self.input_force(motor_angle) + self.a0 * previous_force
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
    fn no_input_force_inside_the_air_gap() {
        assert_eq!(P.input_force(3.0), 0.0);
        assert_eq!(P.force(3.0, 10.0), 5.0);
    }
}
