//! The linear Kalman filter of the method, Eq. (15)-(19), on nalgebra with the state dimension
//! `N` and the measurement dimension `M` as type parameters. The filter does not know what it
//! estimates: the clamping-force estimator is the instance `N = M = 1` with `A = a0`,
//! `B*u` = the input part of Eq. (14) and `H = 1` (Eq. 20-21).
//!
//! Statically sized matrices live on the stack: a step never allocates.

use nalgebra::{allocator::Allocator, DefaultAllocator, DimName, OMatrix, OVector};
use serde::{Deserialize, Serialize};

/// State estimate `x(k|k)` and its covariance `P(k|k)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "OVector<f64, N>: Serialize, OMatrix<f64, N, N>: Serialize"))]
#[serde(bound(
    deserialize = "OVector<f64, N>: Deserialize<'de>, OMatrix<f64, N, N>: Deserialize<'de>"
))]
pub struct KalmanFilter<N: DimName>
where
    DefaultAllocator: Allocator<N> + Allocator<N, N>,
{
    pub x: OVector<f64, N>,
    pub p: OMatrix<f64, N, N>,
}

/// What one measurement update (Eq. 16-17, 19) computed.
#[derive(Clone, Debug, PartialEq)]
pub struct Update<N: DimName, M: DimName>
where
    DefaultAllocator: Allocator<N, M> + Allocator<M>,
{
    /// Kalman gain `K(k)` of Eq. (17).
    pub gain: OMatrix<f64, N, M>,
    /// Innovation `z(k) - H x(k|k-1)` of Eq. (16).
    pub innovation: OVector<f64, M>,
}

impl<N: DimName> KalmanFilter<N>
where
    DefaultAllocator: Allocator<N> + Allocator<N, N>,
{
    pub fn new(x0: OVector<f64, N>, p0: OMatrix<f64, N, N>) -> Self {
        KalmanFilter { x: x0, p: p0 }
    }

    /// Prediction: Eq. (15) without noise, `x(k|k-1) = A x(k-1|k-1) + B u(k)`, and
    /// Eq. (18), `P(k|k-1) = A P(k-1|k-1) A^T + Q`.
    pub fn predict(
        &mut self,
        a: &OMatrix<f64, N, N>,
        bu: &OVector<f64, N>,
        q: &OMatrix<f64, N, N>,
    ) {
        self.x = a * &self.x + bu;
        self.p = a * &self.p * a.transpose() + q;
    }

    /// Measurement update: Eq. (17) `K = P H^T (H P H^T + R)^-1`, Eq. (16)
    /// `x(k|k) = x(k|k-1) + K (z - H x(k|k-1))`, Eq. (19) `P(k|k) = (I - K H) P(k|k-1)`.
    /// Returns `None`, leaving the state untouched, if `H P H^T + R` is singular.
    pub fn update<M: DimName>(
        &mut self,
        z: &OVector<f64, M>,
        h: &OMatrix<f64, M, N>,
        r: &OMatrix<f64, M, M>,
    ) -> Option<Update<N, M>>
    where
        DefaultAllocator: Allocator<M> + Allocator<M, M> + Allocator<N, M> + Allocator<M, N>,
    {
        let s = h * &self.p * h.transpose() + r;
        let gain = &self.p * h.transpose() * s.try_inverse()?;
        let innovation = z - h * &self.x;
        self.x += &gain * &innovation;
        self.p = (OMatrix::<f64, N, N>::identity() - &gain * h) * &self.p;
        Some(Update { gain, innovation })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2, U1, U2};

    /// Steady state of the scalar filter: the positive root of the Riccati equation
    /// `P- = a^2 P- R/(P- + R) + Q`, i.e. `P-^2 + ((1 - a^2) R - Q) P- - Q R = 0`.
    fn riccati_gain(a: f64, q: f64, r: f64) -> f64 {
        let b = (1.0 - a * a) * r - q;
        let p_prior = (-b + (b * b + 4.0 * q * r).sqrt()) / 2.0;
        p_prior / (p_prior + r)
    }

    #[test]
    fn scalar_gain_converges_to_the_riccati_solution() {
        for (a, q, r) in [
            (0.98, 1e-3, 0.05),
            (1.0, 0.1, 1e-4),
            (0.5, 1.0, 1.0),
            (0.999, 1e-4, 0.1),
        ] {
            let mut kf = KalmanFilter::<U1>::new(Vector1::new(0.0), Matrix1::new(1.0));
            let mut gain = 0.0;
            for k in 0..200_000 {
                kf.predict(&Matrix1::new(a), &Vector1::new(k as f64), &Matrix1::new(q));
                gain = kf
                    .update(&Vector1::new(1.0), &Matrix1::new(1.0), &Matrix1::new(r))
                    .unwrap()
                    .gain[0];
            }
            let expected = riccati_gain(a, q, r);
            assert!(
                (gain - expected).abs() <= 1e-12 * expected.max(1.0),
                "a={a} q={q} r={r}: {gain} vs {expected}"
            );
        }
    }

    #[test]
    fn one_scalar_step_by_hand() {
        let mut kf = KalmanFilter::<U1>::new(Vector1::new(10.0), Matrix1::new(1.0));
        kf.predict(&Matrix1::new(0.5), &Vector1::new(2.0), &Matrix1::new(0.75));
        // x- = 0.5*10 + 2 = 7, P- = 0.25 + 0.75 = 1.
        assert_eq!((kf.x[0], kf.p[0]), (7.0, 1.0));
        let u = kf
            .update(&Vector1::new(11.0), &Matrix1::new(1.0), &Matrix1::new(3.0))
            .unwrap();
        // K = 1/4, innovation 4, x = 8, P = 3/4.
        assert_eq!(
            (u.gain[0], u.innovation[0], kf.x[0], kf.p[0]),
            (0.25, 4.0, 8.0, 0.75)
        );
    }

    #[test]
    fn two_state_filter_tracks_a_ramp_from_position_measurements() {
        // Constant-velocity model: the same code with N = 2, M = 1.
        let a = Matrix2::new(1.0, 1.0, 0.0, 1.0);
        let h = Matrix1x2::new(1.0, 0.0);
        let mut kf = KalmanFilter::<U2>::new(Vector2::zeros(), Matrix2::identity() * 100.0);
        for k in 0..500 {
            kf.predict(&a, &Vector2::zeros(), &(Matrix2::identity() * 1e-6));
            kf.update(&Vector1::new(3.0 * k as f64), &h, &Matrix1::new(1.0))
                .unwrap();
        }
        assert!((kf.x[1] - 3.0).abs() < 1e-3, "{}", kf.x[1]);
    }

    #[test]
    fn singular_innovation_covariance_leaves_the_state_untouched() {
        let mut kf = KalmanFilter::<U1>::new(Vector1::new(1.0), Matrix1::new(0.0));
        assert!(kf
            .update(&Vector1::new(5.0), &Matrix1::new(1.0), &Matrix1::new(0.0))
            .is_none());
        assert_eq!((kf.x[0], kf.p[0]), (1.0, 0.0));
    }
}
