//! Sensors: encoder, current sensor and force sensor.
//!
//! The noise of both noisy sensors is drawn once per internal step from a ChaCha8 generator
//! seeded by `noise_seed` (two standard-normal draws per step, whatever the noise levels), so a
//! run depends only on the seed and the number of steps, not on how a caller splits time.

use crate::params::PlantParams;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Sensor readings at one grid point.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Readings {
    /// Encoder angle \[rad\].
    pub(crate) angle: f64,
    /// Measured q-axis current \[A\].
    pub(crate) current: f64,
    /// Measured clamp force \[N\].
    pub(crate) force: f64,
}

/// Quantisation steps of the encoder and the current ADC, computed once from the fixed
/// parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Quantisers {
    /// Encoder resolution 2 pi / counts \[rad\].
    encoder_step: f64,
    /// Codes on either side of zero of the current ADC.
    half_codes: f64,
    /// Current ADC step \[A\].
    lsb: f64,
}

impl Quantisers {
    pub(crate) fn new(p: &PlantParams) -> Self {
        let half_codes = f64::from(1u32 << (p.current_adc_bits.clamp(1, 31) - 1));
        Self {
            encoder_step: TAU / f64::from(p.encoder_counts.max(1)),
            half_codes,
            lsb: p.current_adc_range.abs() / half_codes,
        }
    }

    /// Encoder: theta + `offset` floored to a multiple of 2 pi / counts.
    #[inline]
    pub(crate) fn encoder(&self, theta: f64, offset: f64) -> f64 {
        let res = self.encoder_step;
        ((theta + offset) / res).floor() * res
    }

    /// Current sensor: offset `offset` (the drifting offset plus the electrical-frequency
    /// ripple of the phase offsets, [`crate::Periodic`]) and Gaussian noise, then a symmetric
    /// ADC of `current_adc_bits` over +-`current_adc_range` (rounded to the nearest code,
    /// saturating at the rails).
    #[inline]
    pub(crate) fn current(&self, p: &PlantParams, i_q: f64, offset: f64, normal: f64) -> f64 {
        let raw = i_q + offset + p.current_noise_std * normal;
        let (half_codes, lsb) = (self.half_codes, self.lsb);
        if lsb > 0.0 {
            (raw / lsb).round().max(-half_codes).min(half_codes - 1.0) * lsb
        } else {
            raw
        }
    }
}

/// Force sensor dynamics: the amplifier/anti-alias lag (first order, `force_sensor_tau`) and
/// the placement hysteresis, a play of +-`force_sensor_hysteresis` x the lagged force.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct ForceSensor {
    /// Per-step weight 1 - exp(-dt/tau) of the lag (1 without lag).
    weight: f64,
    /// Lagged force \[N\].
    lagged: f64,
    /// Output of the play \[N\].
    played: f64,
}

impl ForceSensor {
    pub(crate) fn new(p: &PlantParams, dt: f64) -> Self {
        let weight = if p.force_sensor_tau > 0.0 {
            -libm::expm1(-dt / p.force_sensor_tau)
        } else {
            1.0
        };
        Self {
            weight,
            lagged: 0.0,
            played: 0.0,
        }
    }

    /// Reading after one step at the exact force `force`, with noise.
    #[inline]
    fn read(&mut self, p: &PlantParams, force: f64, normal: f64) -> f64 {
        self.lagged += self.weight * (force - self.lagged);
        let play = (p.force_sensor_hysteresis * self.lagged).abs();
        self.played = self.played.max(self.lagged - play).min(self.lagged + play);
        self.played + p.force_noise_std * normal
    }
}

/// The true signals the sensors read at one grid point.
pub(crate) struct Truth {
    pub(crate) theta: f64,
    pub(crate) current: f64,
    pub(crate) force: f64,
    pub(crate) encoder_offset: f64,
    /// Offset of the current sensor at this step, ripple included \[A\].
    pub(crate) current_offset: f64,
}

/// This step's noise: the standard-normal draws of the current and the force sensor.
#[inline]
pub(crate) fn noise(rng: &mut ChaCha8Rng) -> [f64; 2] {
    let n_current: f64 = rng.sample(StandardNormal);
    let n_force: f64 = rng.sample(StandardNormal);
    [n_current, n_force]
}

/// Read every sensor with this step's `noise` ([`noise`]).
#[inline]
pub(crate) fn read(
    p: &PlantParams,
    q: &Quantisers,
    force_sensor: &mut ForceSensor,
    truth: &Truth,
    [n_current, n_force]: [f64; 2],
) -> Readings {
    Readings {
        angle: q.encoder(truth.theta, truth.encoder_offset),
        current: q.current(p, truth.current, truth.current_offset, n_current),
        force: force_sensor.read(p, truth.force, n_force),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_quantises_to_counts() {
        let q = Quantisers::new(&PlantParams::default());
        let res = TAU / 1000.0;
        assert_eq!(q.encoder(0.0, 0.0), 0.0);
        assert_eq!(q.encoder(0.999 * res, 0.0), 0.0);
        assert!((q.encoder(1.001 * res, 0.0) - res).abs() < 1e-15);
        assert!((q.encoder(-0.5 * res, 0.0) + res).abs() < 1e-15);
        assert!((q.encoder(20.0, 0.0) - 20.0).abs() < res);
        assert!((q.encoder(20.0, 1.5) - 21.5).abs() < res);
    }

    #[test]
    fn current_adc_quantises_and_saturates() {
        let p = PlantParams::default();
        let adc = Quantisers::new(&p);
        let lsb = 40.0 / 2048.0;
        let q = adc.current(&p, 5.0, 0.02, 0.0);
        assert!(((q / lsb).round() * lsb - q).abs() < 1e-12);
        assert!((q - 5.02).abs() <= 0.5 * lsb + 1e-12);
        assert_eq!(adc.current(&p, 1e9, 0.0, 0.0), 2047.0 * lsb);
        assert_eq!(adc.current(&p, -1e9, 0.0, 0.0), -40.0);
    }

    #[test]
    fn force_sensor_lags_and_plays() {
        let p = PlantParams {
            force_noise_std: 0.0,
            ..PlantParams::default()
        };
        let dt = p.dt;
        let mut s = ForceSensor::new(&p, dt);
        // A 1 kN step reaches 1 - 1/e of itself after tau (less the play).
        let n = (p.force_sensor_tau / dt).round() as usize;
        let mut y = 0.0;
        for _ in 0..n {
            y = s.read(&p, 1000.0, 0.0);
        }
        let lagged = 1000.0 * (1.0 - (-1.0f64).exp());
        assert!(
            (y - lagged * (1.0 - p.force_sensor_hysteresis)).abs() < 1.0,
            "{y}"
        );
    }
}
