//! A virtual clamping-force sensor for electro-mechanical brakes: the dynamic stiffness model
//! (Eq. 14) and the torque balance model (Eq. 8-10) fused by a Kalman filter (Eq. 15-21) whose
//! noise covariances a real-coded GA tunes offline.
//!
//! The equation numbers are those of the method's paper (Bae, Eum, Lee: "Hybrid Genetic
//! Algorithm and Kalman Filter Approach to Estimate the Clamping Force of Electro-Mechanical
//! Brake").

pub mod adaptive;
pub mod estimator;
pub mod fault;
pub mod kalman;
pub mod stiffness;
pub mod torque_balance;
