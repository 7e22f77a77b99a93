//! The estimator at other communication steps, co-simulated natively in the order and with the
//! clock of the fmpy co-simulation of tests/test_comm_step.py (the same numbers as the two FMUs
//! stepped through fmpy): per step the plant's demand (the profile's 0.2 ms sample at or before
//! `t`), its outputs, the estimator's update as its `fmi2DoStep(t, h)` runs it (discretised
//! for the previous step), then the plant's step. `emb-calibrate steps` writes the fused RMSE
//! of every profile and step case as `steps.json` and its table as `steps.md`
//! ([`StepReport`]): the step table of docs/estimator.md and the README's step figures.

use std::path::Path;

use emb_force::estimator::EstimatorParams;
use emb_force::estimator::VirtualSensor;
use emb_force::fault::FaultDetector;
use plant::profiles::SAMPLE_INTERVAL;
use plant::{Inputs, Plant, PlantParams, Profile};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::CalibrationError;

/// The communication steps of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Steps {
    /// A constant step [s], the clock `t = k*h`.
    Constant(f64),
    /// The two steps [s] alternating, the first first, the clock accumulated (`t += h`).
    Alternating(f64, f64),
}

impl Steps {
    fn at(self, k: usize) -> f64 {
        match self {
            Steps::Constant(h) => h,
            Steps::Alternating(a, b) => {
                if k % 2 == 0 {
                    a
                } else {
                    b
                }
            }
        }
    }
}

/// A step case: its name, its steps and its bound on the fused RMSE as a multiple of the
/// 0.2 ms figure (None: the reference case).
pub type StepCase = (&'static str, Steps, Option<f64>);

/// The step cases of tests/test_comm_step.py, the 0.2 ms reference first.
pub const CASES: [StepCase; 6] = [
    ("0.2 ms", Steps::Constant(2e-4), None),
    ("0.5 ms", Steps::Constant(5e-4), Some(1.1)),
    ("1 ms", Steps::Constant(1e-3), Some(1.1)),
    ("2 ms", Steps::Constant(2e-3), Some(1.25)),
    ("0.2/1 ms", Steps::Alternating(2e-4, 1e-3), Some(1.1)),
    ("0.1 ms", Steps::Constant(1e-4), Some(1.1)),
];

/// The profiles of the step table.
pub const PROFILES: [Profile; 5] = [
    Profile::Stepwise,
    Profile::Ramp,
    Profile::Abs,
    Profile::Panic,
    Profile::Random,
];

/// The RMSE [N] over time (each step weighted by its length) against the exact force of the
/// three estimates of one run.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRmse {
    pub fused: f64,
    pub stiffness: f64,
    pub torque: f64,
}

/// Co-simulates `profile` on `plant` with the estimator `p` (its fault detector as
/// `fault_detection` says) from t = 0 to the profile's end at `steps`.
pub fn cosimulate(
    p: &EstimatorParams,
    profile: Profile,
    plant: &PlantParams,
    steps: Steps,
) -> StepRmse {
    let samples = profile.sample_count();
    let end = samples as f64 * SAMPLE_INTERVAL;
    let mut rig = Plant::new(plant.clone());
    let mut sensor = VirtualSensor::new(p);
    let mut detector = FaultDetector::default();
    let mut discretisation = None;
    let (mut previous, mut t, mut k) = (None, 0.0, 0);
    let (mut weight, mut fused, mut stiffness, mut torque) = (0.0, 0.0, 0.0, 0.0);
    while t < end - 1e-9 {
        let h = steps.at(k);
        let sample = ((t / SAMPLE_INTERVAL + 1e-6) as usize).min(samples - 1);
        let inputs = Inputs {
            force_demand: profile.demand(sample as f64 * SAMPLE_INTERVAL),
            ..Inputs::default()
        };
        let out = rig.outputs();
        let interval = previous.unwrap_or(h);
        let d = match discretisation {
            Some((given, d)) if given == interval => d,
            _ => discretisation.insert((interval, p.at_step(interval))).1,
        };
        let e = *detector.step(&mut sensor, p, &d, out.motor_angle, out.motor_current_q);
        let square = |x: f64| (x - out.clamp_force) * (x - out.clamp_force);
        weight += h;
        fused += h * square(e.clamp_force);
        stiffness += h * square(e.stiffness);
        torque += h * square(e.torque);
        rig.advance_by(h, &inputs);
        previous = Some(h);
        k += 1;
        t = match steps {
            Steps::Constant(h) => k as f64 * h,
            Steps::Alternating(..) => t + h,
        };
    }
    StepRmse {
        fused: (fused / weight).sqrt(),
        stiffness: (stiffness / weight).sqrt(),
        torque: (torque / weight).sqrt(),
    }
}

/// One profile at every step case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    pub profile: Profile,
    /// One per case of [`CASES`].
    pub cells: Vec<StepRmse>,
}

impl StepRow {
    /// Whether the case `i` of [`CASES`] meets its targets: the fused RMSE below the stiffness
    /// model's and within the case's bound of the 0.2 ms figure.
    pub fn meets(&self, i: usize) -> bool {
        let cell = self.cells[i];
        cell.fused < cell.stiffness
            && CASES[i]
                .2
                .is_none_or(|bound| cell.fused <= bound * self.cells[0].fused)
    }
}

/// Every profile of [`PROFILES`] at every case of [`CASES`]: `steps.json`, and its table as
/// `steps.md`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// The names of [`CASES`].
    pub cases: Vec<String>,
    /// Their bounds, as multiples of the 0.2 ms figure.
    pub bounds: Vec<Option<f64>>,
    pub rows: Vec<StepRow>,
}

impl StepReport {
    /// Measures every run on the default plant with the estimator `p`.
    pub fn measure(p: &EstimatorParams) -> Self {
        let plant = PlantParams::default();
        let runs: Vec<StepRmse> = PROFILES
            .iter()
            .flat_map(|&profile| CASES.iter().map(move |&(_, steps, _)| (profile, steps)))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|(profile, steps)| cosimulate(p, profile, &plant, steps))
            .collect();
        StepReport {
            cases: CASES.iter().map(|c| c.0.to_owned()).collect(),
            bounds: CASES.iter().map(|c| c.2).collect(),
            rows: PROFILES
                .iter()
                .zip(runs.chunks(CASES.len()))
                .map(|(&profile, cells)| StepRow {
                    profile,
                    cells: cells.to_vec(),
                })
                .collect(),
        }
    }

    /// The table of docs/estimator.md: the fused RMSE [N] per profile and case, in bold where
    /// the case misses a target, and the stiffness model's at 0.2 ms.
    pub fn markdown(&self) -> String {
        let mut md = format!(
            "| profile | {} | stiffness model |\n",
            self.cases.join(" | ")
        );
        md.push_str(&format!("|---|{}---|\n", "---|".repeat(self.cases.len())));
        for row in &self.rows {
            let cells: Vec<String> = row
                .cells
                .iter()
                .enumerate()
                .map(|(i, c)| {
                    if row.meets(i) {
                        format!("{:.1}", c.fused)
                    } else {
                        format!("**{:.1}**", c.fused)
                    }
                })
                .collect();
            md.push_str(&format!(
                "| {} | {} | {:.1} |\n",
                row.profile,
                cells.join(" | "),
                row.cells[0].stiffness
            ));
        }
        md
    }

    /// Writes [`Self::markdown`] to `markdown` and the report as JSON to `json`, each
    /// atomically.
    ///
    /// # Errors
    /// [`CalibrationError::Io`] naming the file that could not be written.
    pub fn write(&self, markdown: &Path, json: &Path) -> Result<(), CalibrationError> {
        crate::recording::write_atomic(markdown, |out| {
            std::io::Write::write_all(out, self.markdown().as_bytes())
        })
        .map_err(|e| CalibrationError::io(markdown, e))?;
        crate::write_json(json, self)
    }
}
