//! The adaptive mode ([`emb_force::adaptive`]) calibrated and judged: the GA tunes its three
//! noise genes on the training recording of the nominal virtual bench ([`tune_adaptive`]), and
//! [`judge`] evaluates both modes and both single models on plant variants the tuning never saw.
//!
//! # The objective
//! The adaptation (contact angle and stiffness scale) depends on the torque model and the
//! encoder only, not on the filter's Q and R: the sensor is run once in the adaptive mode
//! ([`AdaptiveOutputs`]), which gives per sample the adapted `B*u`, the measurement `z` and the
//! torque model's sign factor that sets the standstill weight of R. Each evaluation then runs the filter alone
//! through the sensor's own [`fuse_with`] and [`adaptive_noise`], so its estimate is the
//! sensor's bit for bit.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::recording::{Column, Recording};
use crate::virtual_bench::record_with;
use crate::{rmse, rmse_of_sse, CalibrationError, Reference};
use emb_force::adaptive::{bounds, Point, BINS};
use emb_force::estimator::{
    adaptive_noise, fuse_with, Estimate, EstimatorParams, SampleStatus, VirtualSensor,
};
use emb_force::kalman::KalmanFilter;
use emb_force::torque_balance::Differentiator;
use ga::{GaOptions, GaResult};
use nalgebra::{Matrix1, Matrix4, Vector1, Vector4};
use plant::{Plant, PlantParams, Profile};

/// `params` in the adaptive mode.
pub fn adaptive(params: &EstimatorParams) -> EstimatorParams {
    let mut p = *params;
    p.adaptive.estimator_mode = 1;
    p
}

/// What the adaptive sensor's models give over a recording, per sample: the adapted `B*u`, the
/// filter's measurement `z` ([`emb_force::adaptive::Adaptation::measurement`]), the torque
/// model's sign factor of the differentiator's speed, and whether the sensor uses the sample.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveOutputs {
    input_force: Vec<f64>,
    measurement: Vec<f64>,
    sign: Vec<f64>,
    used: Vec<bool>,
}

impl AdaptiveOutputs {
    /// Runs the sensor in the adaptive mode with `p`'s model and adaptation constants over the
    /// recording at its reference period (Q and R do not matter).
    pub fn new(rec: &Recording, p: &EstimatorParams) -> Self {
        let p = adaptive(p);
        let d = p.at_step(p.sample_period);
        let n = rec.len();
        let mut out = AdaptiveOutputs {
            input_force: Vec::with_capacity(n),
            measurement: Vec::with_capacity(n),
            sign: Vec::with_capacity(n),
            used: Vec::with_capacity(n),
        };
        let mut sensor = VirtualSensor::new(&p);
        // The sensor's differentiator, fed the samples the sensor uses, gives its speed and
        // filtered angle.
        let mut differentiator = Differentiator::default();
        for (&angle, &current) in rec.motor_angle().iter().zip(rec.motor_current_q()) {
            let e = *sensor.step(&p, &d, angle, current);
            let used = matches!(e.status, SampleStatus::Ok | SampleStatus::SingularUpdate);
            let (sign, input_force, measurement) = if used {
                let motion = differentiator.update(
                    angle,
                    current,
                    p.differentiator_bandwidth,
                    d.substeps,
                    d.substep,
                );
                let curve = sensor.curve(&p, &d.stiffness);
                let sign = p.torque_balance.sign(motion.speed);
                (
                    sign,
                    curve.input_force(angle),
                    sensor
                        .adaptation()
                        .measurement(e.torque, &curve, angle, motion.angle, sign),
                )
            } else {
                (0.0, 0.0, 0.0)
            };
            out.input_force.push(input_force);
            out.measurement.push(measurement);
            out.sign.push(sign);
            out.used.push(used);
        }
        out
    }

    /// RMSE against `reference` (NaN samples left out) of the adaptive sensor's fused estimate
    /// with the filter constants of `p`; NaN if the filter diverges (the sensor would restart).
    pub fn rmse(&self, reference: &[f64], p: &EstimatorParams) -> f64 {
        let d = p.at_step(p.sample_period);
        let mut filter = KalmanFilter::new(Vector1::new(0.0), Matrix1::new(p.initial_covariance));
        let (mut sse, mut samples) = (0.0, 0);
        for (k, &f) in reference.iter().enumerate().take(self.used.len()) {
            if self.used[k] {
                let (q, r) = adaptive_noise(p, &d, self.sign[k]);
                fuse_with(
                    &mut filter,
                    d.stiffness.a0,
                    q,
                    r,
                    self.input_force[k],
                    self.measurement[k],
                );
                if !(filter.x[0].abs() <= p.force_limit && filter.p[0].is_finite()) {
                    return f64::NAN;
                }
            }
            if !f.is_nan() {
                sse += (filter.x[0] - f) * (filter.x[0] - f);
                samples += 1;
            }
        }
        rmse_of_sse(sse, samples)
    }
}

/// `p` with the torque curve of its adaptive mode identified on `rec`: the sensor run in the
/// adaptive mode without forgetting (the longest `adaptation_time_constant`) over the
/// recording, then the weighted least-squares fit of `b0 + b1 x + b2 x^2 + b3 x^3`, `x =
/// max(angle - contact_angle, 0)`, to the points of its bins (the torque model's apply/release
/// mean per angle bin).
///
/// # Errors
/// Fewer bins seen in both directions than coefficients, or a singular fit.
pub fn identify_torque_curve(
    rec: &Recording,
    p: &EstimatorParams,
) -> Result<EstimatorParams, CalibrationError> {
    let mut q = adaptive(p);
    q.adaptive.adaptation_time_constant = bounds::TIME_CONSTANT.1.unwrap_or(1e5);
    let mut sensor = VirtualSensor::new(&q);
    for (&angle, &current) in rec.motor_angle().iter().zip(rec.motor_current_q()) {
        sensor.update(&q, angle, current);
    }
    let mut points = [Point::default(); BINS];
    let n = sensor.adaptation().points(&mut points);
    let (mut a, mut b) = (Matrix4::zeros(), Vector4::zeros());
    for point in &points[..n] {
        let x = (point.angle - p.stiffness.contact_angle).max(0.0);
        let phi = Vector4::new(x * x * x, x * x, x, 1.0);
        a += point.weight * phi * phi.transpose();
        b += point.weight * point.force * phi;
    }
    let fit = a
        .cholesky()
        .map(|c| c.solve(&b))
        .filter(|_| n >= 4)
        .ok_or_else(|| {
            CalibrationError::data(
                rec.origin(),
                format!("the torque curve needs 4 angle bins seen applying and releasing, {n} are"),
            )
        })?;
    let mut out = *p;
    out.adaptive.torque_curve_b3 = fit[0];
    out.adaptive.torque_curve_b2 = fit[1];
    out.adaptive.torque_curve_b1 = fit[2];
    out.adaptive.torque_curve_b0 = fit[3];
    Ok(out)
}

/// The search range of the genes, decimal logarithms of adaptive_process_noise,
/// adaptive_measurement_noise and standstill_noise_ratio; every gene runs over `[0, 1]`.
pub const GENE_RANGES: [(f64, f64); 3] = [(-6.0, 2.0), (-6.0, 2.0), (0.0, 4.0)];

/// `p` with the adaptive noise of a chromosome.
pub fn decode(p: &EstimatorParams, genes: &[f64]) -> EstimatorParams {
    let at = |i: usize| {
        let (lo, hi) = GENE_RANGES[i];
        10f64.powf(lo + (hi - lo) * genes[i].clamp(0.0, 1.0))
    };
    let mut p = adaptive(p);
    p.adaptive.adaptive_process_noise = at(0);
    p.adaptive.adaptive_measurement_noise = at(1);
    p.adaptive.standstill_noise_ratio = at(2);
    p
}

/// The result of [`tune_adaptive`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveTuning {
    /// The given parameters, adaptive mode, with the tuned noise.
    pub params: EstimatorParams,
    /// RMSE of the tuned adaptive filter against the reference [N].
    pub rmse: f64,
    pub ga: GaResult,
    /// Wall time: the models once and the GA [s].
    pub seconds: f64,
}

/// Identifies the torque curve on `rec` ([`identify_torque_curve`]), then GA-tunes
/// adaptive_process_noise, adaptive_measurement_noise and standstill_noise_ratio (log genes over
/// [`GENE_RANGES`]) on `rec` against `reference`, the other constants those of `p`, with the
/// method's GA settings `ga` (its `initial_range` is replaced by `[0, 1]`).
///
/// # Errors
/// A recording without the reference; that of [`identify_torque_curve`]; invalid GA settings.
pub fn tune_adaptive(
    rec: &Recording,
    p: &EstimatorParams,
    reference: Reference,
    ga: &GaOptions,
) -> Result<AdaptiveTuning, CalibrationError> {
    let start = Instant::now();
    let force = rec.require(reference.column())?;
    let p = &identify_torque_curve(rec, p)?;
    let outputs = AdaptiveOutputs::new(rec, p);
    let options = GaOptions {
        initial_range: (0.0, 1.0),
        ..ga.clone()
    };
    let objective = |batch: &[&[f64]]| {
        batch
            .iter()
            .map(|genes| {
                let q = decode(p, genes);
                if q.validate().is_ok() {
                    outputs.rmse(force, &q)
                } else {
                    f64::NAN
                }
            })
            .collect()
    };
    let result = ga::minimise_batched(GENE_RANGES.len(), 2, objective, &options, |_| {})?;
    Ok(AdaptiveTuning {
        params: decode(p, &result.best_genes),
        rmse: result.best_objective,
        ga: result,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// A plant the adaptive mode is judged on: parameters, and tunables changed during the run.
#[derive(Clone, Debug)]
pub struct Variant {
    pub name: String,
    pub plant: PlantParams,
    /// Pad wear added right after power-up [m] (so that it opens the contact point).
    pub wear_after_power_up: f64,
    /// `(t, s)`: at time `t` [s] the tunable stiffness_scale becomes `s`.
    pub stiffness_step: Option<(f64, f64)>,
}

impl Variant {
    /// `plant` as it is.
    pub fn new(name: &str, plant: PlantParams) -> Self {
        Variant {
            name: name.to_owned(),
            plant,
            wear_after_power_up: 0.0,
            stiffness_step: None,
        }
    }

    /// Records `profile` on this plant (the estimator columns: `p`'s).
    pub fn record(&self, profile: Profile, p: &EstimatorParams) -> Recording {
        record_with(profile, &self.plant, p, |t, plant: &mut Plant| {
            let mut tunables = plant.tunables();
            if t == 0.0 && self.wear_after_power_up != 0.0 {
                tunables.pad_wear += self.wear_after_power_up;
                plant.set_tunables(tunables);
            }
            if let Some((at, scale)) = self.stiffness_step {
                if t >= at && tunables.stiffness_scale != scale {
                    tunables.stiffness_scale = scale;
                    plant.set_tunables(tunables);
                }
            }
        })
    }
}

/// The nominal plant and the variants of the judgement: stiffness_scale 0.8 and 1.25,
/// encoder_offset +-0.5 and +-2 rad, pad wear opening the contact point by 1 rad of motor angle
/// (`gamma` of wear, right after power-up), friction_scale 0.5 and 2.
pub fn variants(nominal: &PlantParams) -> Vec<Variant> {
    let with = |name: &str, f: &dyn Fn(&mut PlantParams)| {
        let mut p = nominal.clone();
        f(&mut p);
        Variant::new(name, p)
    };
    let mut worn = Variant::new("pad wear 1 rad", nominal.clone());
    worn.wear_after_power_up = nominal.gamma;
    vec![
        Variant::new("nominal", nominal.clone()),
        with("stiffness_scale 0.8", &|p| p.stiffness_scale = 0.8),
        with("stiffness_scale 1.25", &|p| p.stiffness_scale = 1.25),
        with("encoder_offset +0.5 rad", &|p| p.encoder_offset = 0.5),
        with("encoder_offset -0.5 rad", &|p| p.encoder_offset = -0.5),
        with("encoder_offset +2 rad", &|p| p.encoder_offset = 2.0),
        with("encoder_offset -2 rad", &|p| p.encoder_offset = -2.0),
        worn,
        with("friction_scale 0.5", &|p| p.friction_scale = 0.5),
        with("friction_scale 2", &|p| p.friction_scale = 2.0),
    ]
}

/// The first sample after three apply/release cycles of the demand: the third time a falling
/// demand turns to rising (the fourth apply starts); the length if there are fewer.
pub fn after_three_cycles(demand: &[f64]) -> usize {
    let (mut falling, mut cycles) = (false, 0);
    for k in 1..demand.len() {
        let change = demand[k] - demand[k - 1];
        if change < 0.0 {
            falling = true;
        } else if change > 0.0 && falling {
            falling = false;
            cycles += 1;
            if cycles == 3 {
                return k;
            }
        }
    }
    demand.len()
}

/// RMSE [N] against the exact force from sample `from` on: the method's single models, both
/// modes, and the adaptive mode's last contact shift [rad] and stiffness scale.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Figures {
    pub stiffness_model: f64,
    pub torque_model: f64,
    pub method: f64,
    pub adaptive: f64,
    pub contact_shift: f64,
    pub stiffness_scale: f64,
}

impl Figures {
    /// The better single model's RMSE.
    pub fn better_model(&self) -> f64 {
        self.stiffness_model.min(self.torque_model)
    }
}

/// The estimator run over a recording with `p`: every sample's outputs, and the curve's
/// (contact angle, stiffness scale) after the last sample.
pub fn run(rec: &Recording, p: &EstimatorParams) -> (Vec<Estimate>, Vec<(f64, f64)>) {
    let mut sensor = VirtualSensor::new(p);
    let (mut estimates, mut curve) = (Vec::with_capacity(rec.len()), Vec::with_capacity(rec.len()));
    for (&a, &i) in rec.motor_angle().iter().zip(rec.motor_current_q()) {
        estimates.push(*sensor.update(p, a, i));
        curve.push(sensor.curve_estimate(p));
    }
    (estimates, curve)
}

/// The [`Figures`] of `method` and its adaptive counterpart `adaptive` on `rec` after three
/// apply/release cycles.
pub fn figures(rec: &Recording, method: &EstimatorParams, adaptive: &EstimatorParams) -> Figures {
    let exact = rec.column(Column::ClampForce).unwrap_or(&[]);
    let from = after_three_cycles(rec.column(Column::ForceDemand).unwrap_or(&[]));
    let (m, _) = run(rec, method);
    let (a, curve) = run(rec, adaptive);
    let after = |e: &[Estimate], f: fn(&Estimate) -> f64| {
        let x: Vec<f64> = e[from..].iter().map(f).collect();
        rmse(&x, &exact[from..])
    };
    let (c, s) = curve.last().copied().unwrap_or((f64::NAN, f64::NAN));
    Figures {
        stiffness_model: after(&m, |e| e.stiffness),
        torque_model: after(&m, |e| e.torque),
        method: after(&m, |e| e.clamp_force),
        adaptive: after(&a, |e| e.clamp_force),
        contact_shift: c - method.stiffness.contact_angle,
        stiffness_scale: s,
    }
}

/// How the adaptive mode follows a step of the plant's stiffness_scale from 1 to `scale` at
/// `at` on `profile`: its stiffness scale estimate at the step, 2 s after it and at the end, and
/// the time after which it stays within 10 % of the step (relative to the estimate at the step,
/// `estimate * scale`), `None` if it never does.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepResponse {
    pub at_step: f64,
    pub after_2s: f64,
    pub at_end: f64,
    pub settled: Option<f64>,
}

/// [`StepResponse`] of the adaptive parameters `p`.
pub fn stiffness_step_tracking(
    nominal: &PlantParams,
    p: &EstimatorParams,
    profile: Profile,
    at: f64,
    scale: f64,
) -> StepResponse {
    let mut variant = Variant::new("stiffness step", nominal.clone());
    variant.stiffness_step = Some((at, scale));
    let rec = variant.record(profile, p);
    let (_, curve) = run(&rec, p);
    let t = rec.time();
    let k0 = t.iter().position(|&x| x >= at).unwrap_or(t.len() - 1);
    let k2 = t.iter().position(|&x| x >= at + 2.0).unwrap_or(t.len() - 1);
    let before = curve[k0].1;
    let target = before * scale;
    let band = 0.1 * (target - before).abs();
    let settled = match (k0..curve.len())
        .rev()
        .find(|&k| (curve[k].1 - target).abs() > band)
    {
        None => Some(0.0),
        Some(last_out) => (last_out + 1 < curve.len()).then(|| t[last_out + 1] - at),
    };
    StepResponse {
        at_step: before,
        after_2s: curve[k2].1,
        at_end: curve[curve.len() - 1].1,
        settled,
    }
}

/// One row of the judgement: a plant variant on a profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Judged {
    pub variant: String,
    pub profile: Profile,
    pub figures: Figures,
}

/// [`figures`] of every variant on every profile (in parallel), in that order.
pub fn judge(
    variants: &[Variant],
    profiles: &[Profile],
    method: &EstimatorParams,
    adaptive: &EstimatorParams,
) -> Vec<Judged> {
    use rayon::prelude::*;
    let cases: Vec<(&Variant, Profile)> = variants
        .iter()
        .flat_map(|v| profiles.iter().map(move |&p| (v, p)))
        .collect();
    cases
        .par_iter()
        .map(|&(v, profile)| Judged {
            variant: v.name.clone(),
            profile,
            figures: figures(&v.record(profile, method), method, adaptive),
        })
        .collect()
}

/// The Markdown table of a judgement: RMSE after three apply/release cycles of both single
/// models and both modes, the adaptive mode against its own nominal figure on the profile (the
/// row `nominal`) and against the better single model, and its final estimates.
pub fn markdown(rows: &[Judged]) -> String {
    let mut out = String::from(
        "| plant | profile | stiffness model [N] | torque model [N] | method mode [N] | adaptive mode [N] | adaptive / own nominal | adaptive / better model | contact shift [rad] | stiffness scale |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let f = &r.figures;
        let nominal = rows
            .iter()
            .find(|n| n.variant == "nominal" && n.profile == r.profile)
            .map_or(f64::NAN, |n| n.figures.adaptive);
        out.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.3} | {:.3} | {:+.3} | {:.3} |\n",
            r.variant,
            r.profile,
            f.stiffness_model,
            f.torque_model,
            f.method,
            f.adaptive,
            f.adaptive / nominal,
            f.adaptive / f.better_model(),
            f.contact_shift,
            f.stiffness_scale
        ));
    }
    out
}
