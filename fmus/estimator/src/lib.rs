//! `EmbForceEstimator.so`: the estimator model behind the FMI 2.0 Co-Simulation API.

fmi2_glue::export_fmi2!(emb_force::fmu::EstimatorFmu);
