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

/// Encoder: the angle floored to a multiple of 2 pi / counts (zero at the released position).
pub(crate) fn encoder(p: &PlantParams, theta: f64) -> f64 {
    let res = TAU / f64::from(p.encoder_counts.max(1));
    (theta / res).floor() * res
}

/// Current sensor: offset and Gaussian noise, then a symmetric ADC of `current_adc_bits`
/// over +-`current_adc_range` (rounded to the nearest code, saturating at the rails).
pub(crate) fn current_sensor(p: &PlantParams, i_q: f64, normal: f64) -> f64 {
    let raw = i_q + p.current_offset + p.current_noise_std * normal;
    let half_codes = 2f64.powi(p.current_adc_bits.clamp(1, 52) as i32 - 1);
    let lsb = p.current_adc_range.abs() / half_codes;
    if lsb > 0.0 {
        (raw / lsb).round().max(-half_codes).min(half_codes - 1.0) * lsb
    } else {
        raw
    }
}

/// Force sensor: exact clamp force plus Gaussian noise.
pub(crate) fn force_sensor(p: &PlantParams, force: f64, normal: f64) -> f64 {
    force + p.force_noise_std * normal
}

/// Read every sensor, drawing this step's noise.
pub(crate) fn read(
    p: &PlantParams,
    rng: &mut ChaCha8Rng,
    theta: f64,
    i_q: f64,
    force: f64,
) -> Readings {
    let n_current: f64 = rng.sample(StandardNormal);
    let n_force: f64 = rng.sample(StandardNormal);
    Readings {
        angle: encoder(p, theta),
        current: current_sensor(p, i_q, n_current),
        force: force_sensor(p, force, n_force),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_quantises_to_counts() {
        let p = PlantParams::default();
        let res = TAU / 1000.0;
        assert_eq!(encoder(&p, 0.0), 0.0);
        assert_eq!(encoder(&p, 0.999 * res), 0.0);
        assert!((encoder(&p, 1.001 * res) - res).abs() < 1e-15);
        assert!((encoder(&p, -0.5 * res) + res).abs() < 1e-15);
        assert!((encoder(&p, 20.0) - 20.0).abs() < res);
    }

    #[test]
    fn current_adc_quantises_and_saturates() {
        let p = PlantParams::default();
        let lsb = 40.0 / 2048.0;
        let q = current_sensor(&p, 5.0, 0.0);
        assert!(((q / lsb).round() * lsb - q).abs() < 1e-12);
        assert!((q - 5.02).abs() <= 0.5 * lsb + 1e-12);
        assert_eq!(current_sensor(&p, 1e9, 0.0), 2047.0 * lsb);
        assert_eq!(current_sensor(&p, -1e9, 0.0), -40.0);
    }
}
