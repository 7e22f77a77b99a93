//! Caliper: air gap, nonlinear stiffness, viscoelastic relaxation and hysteresis.
//!
//! Pad travel x = gamma*theta (the kinematics of Eq. (6)), compression
//! delta = max(x - gap + dtv, 0) and elastic force F_e = s*(k1*delta + k3*delta^3), where the
//! gap, the stiffness factor s and the disc thickness variation dtv are the drifted ones of
//! [`crate::drift`].
//! Two quasi-linear viscoelastic Maxwell branches dF_i/dt = g_i dF_e/dt - F_i/tau_i add a force
//! that is elevated while applying and reduced while releasing (the dynamics of Section III.A),
//! and an elasto-plastic element of stiffness k_h, bounded by |F_h| <= h0 + h*F_e in contact
//! (guide-pin and abutment friction: a constant part and one growing with the force), adds
//! hysteresis.
//! Clamp force F = max(F_e + F_1 + F_2 + F_h, 0) in contact, zero inside the air gap.

use crate::params::PlantParams;
use serde::{Deserialize, Serialize};

/// State of the caliper between steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Caliper {
    /// Per-step decay exp(-dt/tau_i) of each Maxwell branch.
    decay: [f64; 2],
    /// Per-step input weight g_i * (1 - decay_i) * tau_i / dt (exact for F_e linear in a step).
    weight: [f64; 2],
    /// Compression delta at the last update \[m\].
    delta: f64,
    /// Elastic force F_e at the last update \[N\].
    pub(crate) elastic: f64,
    /// Maxwell branch forces F_i \[N\].
    pub(crate) maxwell: [f64; 2],
    /// Hysteresis element force F_h \[N\].
    pub(crate) hysteresis: f64,
    /// Clamp force F \[N\].
    pub(crate) force: f64,
}

impl Caliper {
    /// Released caliper (theta = 0, open air gap) with step constants for `dt`.
    pub(crate) fn new(p: &PlantParams, dt: f64) -> Self {
        let mut decay = [0.0; 2];
        let mut weight = [0.0; 2];
        for ((d, w), (&g, &tau)) in decay
            .iter_mut()
            .zip(weight.iter_mut())
            .zip(p.maxwell_gain.iter().zip(p.maxwell_tau.iter()))
        {
            // A non-positive time constant relaxes instantly: the branch carries no force.
            if tau > 0.0 {
                let x = dt / tau;
                *d = libm::exp(-x);
                *w = g * -libm::expm1(-x) / x;
            }
        }
        Self {
            decay,
            weight,
            delta: 0.0,
            elastic: 0.0,
            maxwell: [0.0; 2],
            hysteresis: 0.0,
            force: 0.0,
        }
    }

    /// Move the caliper to the motor angle `theta` reached at the end of a step, with the air
    /// gap `gap` \[m\], stiffness factor `s` and thickness-variation offset `dtv` \[m\].
    #[inline]
    pub(crate) fn update(&mut self, p: &PlantParams, theta: f64, gap: f64, s: f64, dtv: f64) {
        let delta = (p.gamma * theta - gap + dtv).max(0.0);
        let elastic = s * (p.k1 + p.k3 * delta * delta) * delta;
        let d_elastic = elastic - self.elastic;
        for ((f, d), w) in self
            .maxwell
            .iter_mut()
            .zip(self.decay.iter())
            .zip(self.weight.iter())
        {
            *f = d * *f + w * d_elastic;
        }
        let bound = if delta > 0.0 {
            p.hysteresis_constant.abs() + (p.hysteresis_fraction * elastic).abs()
        } else {
            0.0
        };
        let h = self.hysteresis + s * p.hysteresis_stiffness * (delta - self.delta);
        self.hysteresis = h.max(-bound).min(bound);
        self.delta = delta;
        self.elastic = elastic;
        self.force = if delta > 0.0 {
            (elastic + self.maxwell[0] + self.maxwell[1] + self.hysteresis).max(0.0)
        } else {
            0.0
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Hold a position reached by a fast ramp and check the relaxation toward F_e with both
    /// Maxwell time constants: F - F_e = sum g_i dF_e exp(-t/tau_i) (hysteresis saturated).
    #[test]
    fn position_hold_relaxes_with_both_time_constants() {
        let p = PlantParams::default();
        let dt = p.dt;
        let mut c = Caliper::new(&p, dt);
        let theta_c = p.contact_angle();
        let theta_hold = theta_c + 0.25e-3 / p.gamma; // 0.25 mm compression
        let n_ramp = 100; // 1 ms ramp, far shorter than either time constant
        for k in 0..=n_ramp {
            let theta = theta_c + (theta_hold - theta_c) * k as f64 / n_ramp as f64;
            c.update(&p, theta, p.air_gap, 1.0, 0.0);
        }
        let fe = c.elastic;
        assert!((4_000.0..5_000.0).contains(&fe), "F_e = {fe}");
        // Overshoot right after the ramp: close to (1 + g1 + g2 + h) * F_e + h0.
        let over = (c.force - p.hysteresis_constant) / fe - 1.0;
        assert!((0.14..0.156).contains(&over), "overshoot {over}");
        let mut t = 0.0;
        let check = |c: &Caliper, t: f64| {
            let expect: f64 = p
                .maxwell_gain
                .iter()
                .zip(p.maxwell_tau.iter())
                .map(|(g, tau)| g * fe * (-t / tau).exp())
                .sum();
            let visco = c.force - fe - c.hysteresis;
            assert!(
                (visco - expect).abs() < 0.02 * expect.max(1.0) + 2.0,
                "t = {t}: {visco} vs {expect}"
            );
        };
        for &t_check in &[0.05, 0.2, 0.8, 2.0, 5.0] {
            while t < t_check - 0.5 * dt {
                c.update(&p, theta_hold, p.air_gap, 1.0, 0.0);
                t += dt;
            }
            check(&c, t);
        }
        // After many slow time constants only elastic force and hysteresis remain.
        assert!((c.force - fe - c.hysteresis).abs() < 1.0);
        let bound = p.hysteresis_constant + p.hysteresis_fraction * fe;
        assert!((c.hysteresis - bound).abs() < 1e-6 * fe);
    }

    #[test]
    fn no_force_in_air_gap_and_branches_decay() {
        let p = PlantParams::default();
        let mut c = Caliper::new(&p, p.dt);
        let theta_c = p.contact_angle();
        c.update(&p, theta_c + 5.0, p.air_gap, 1.0, 0.0);
        assert!(c.force > 0.0);
        c.update(&p, 0.5 * theta_c, p.air_gap, 1.0, 0.0);
        assert_eq!(c.force, 0.0);
        assert_eq!(c.hysteresis, 0.0);
        for _ in 0..200_000 {
            c.update(&p, 0.5 * theta_c, p.air_gap, 1.0, 0.0);
            assert_eq!(c.force, 0.0);
        }
        assert!(c.maxwell.iter().all(|f| f.abs() < 1e-3));
    }
}
