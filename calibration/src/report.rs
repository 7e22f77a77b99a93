//! The method's table (Section V.B): per recording, the RMSE against the exact clamp force of
//! the dynamic stiffness model (Eq. 14), the torque balance model (Eq. 8-10), the untuned
//! filter (Q = R = P0 = 1) and the GA-tuned filter, with the improvement of the tuned filter in
//! percent, `100 (1 - tuned / reference)`, over the untuned filter and over the better single
//! model. When the run tuned the filter, a column gives what the GA with the method's exact
//! settings (linear genes, every default) reaches as well. Written as Markdown and JSON; the
//! forces are plotted as PNG.
//!
//! Every figure comes from the estimator run as the FMU runs it
//! ([`crate::virtual_bench::estimate`]):
//! the models' RMSE from its `clamp_force_stiffness` and `clamp_force_torque` outputs, the
//! filters' from `clamp_force_estimate`.

use std::fmt::Write as _;
use std::path::Path;

#[cfg(feature = "plots")]
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::tune::{GeneScale, Tuning};
use super::{rmse, CalibrationError, Candidate, Reference};
#[cfg(feature = "plots")]
use crate::recording::publish;
use crate::recording::{write_atomic, Column, Recording};
use crate::virtual_bench::estimate;
use emb_force::estimator::{Estimate, EstimatorParams};

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The profile or file the recording came from.
    pub recording: String,
    /// Whether the tuning saw this recording's profile.
    pub held_out: bool,
    pub samples: usize,
    /// RMSE of the dynamic stiffness model, Eq. (14) [N].
    pub stiffness: f64,
    /// RMSE of the torque balance model, Eq. (8)-(10) [N].
    pub torque_balance: f64,
    /// RMSE of the untuned filter, Q = R = P0 = 1 [N].
    pub untuned: f64,
    /// RMSE of the GA-tuned filter [N].
    pub tuned: f64,
    /// RMSE of the filter the GA finds with the method's exact settings, if the run tuned [N].
    pub method_settings: Option<f64>,
    /// `100 (1 - tuned / untuned)` [%].
    pub improvement_vs_untuned: f64,
    /// `100 (1 - tuned / min(stiffness, torque_balance))` [%].
    pub improvement_vs_best_model: f64,
}

/// The table and the filters it compares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The virtual bench plant the recordings were made on, as the `--set-plant` assignments
    /// over its default parameters (empty: the defaults); `None` for recordings from files.
    pub plant: Option<Vec<String>>,
    /// The tuned estimator.
    pub tuned: EstimatorParams,
    /// The same models with the method's untuned filter.
    pub untuned: EstimatorParams,
    pub rows: Vec<Row>,
    /// How the tuned filter was found, if this run tuned it.
    pub tuning: Option<TuningSummary>,
    /// The GA run with the method's exact settings on the same recording (not baked), if this
    /// run tuned.
    pub method_tuning: Option<TuningSummary>,
    /// The settings of standstill speed and differentiator bandwidth tried, if this run chose
    /// them ([`super::calibrate`]).
    pub candidates: Option<Vec<Candidate>>,
}

/// The GA run behind the tuned filter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TuningSummary {
    /// The recording the GA tuned on and the column it fitted.
    pub recording: String,
    pub reference: String,
    pub options: super::tune::TuneOptions,
    pub process_noise: f64,
    pub measurement_noise: f64,
    pub ratio: f64,
    pub steady_state_gain: f64,
    /// The GA's best objective (RMSE against the reference) [N].
    pub objective: f64,
    pub generations: usize,
    pub evaluations: usize,
    pub converged: bool,
    /// Wall time of the GA run [s].
    pub wall_time: f64,
    /// The independent scan of the RMSE over Q/R: its optimum, and whether the GA could reach it.
    pub scan_best_ratio: f64,
    pub scan_best_rmse: f64,
    pub scan_reachable_optimum: bool,
}

impl TuningSummary {
    /// The summary of `tuning`, made on `recording` against `reference` in `wall_time` seconds.
    pub fn new(
        tuning: &Tuning,
        recording: &Recording,
        reference: Reference,
        wall_time: f64,
    ) -> Self {
        TuningSummary {
            recording: recording.origin().to_owned(),
            reference: reference.column().name().to_owned(),
            options: tuning.options.clone(),
            process_noise: tuning.params.process_noise,
            measurement_noise: tuning.params.measurement_noise,
            ratio: tuning.ratio,
            steady_state_gain: tuning.steady_state_gain,
            objective: tuning.rmse,
            generations: tuning.ga.generations.len(),
            evaluations: tuning.ga.evaluations,
            converged: tuning.ga.converged,
            wall_time,
            scan_best_ratio: tuning.scan.best_ratio,
            scan_best_rmse: tuning.scan.best_rmse,
            scan_reachable_optimum: tuning.scan.reachable_optimum,
        }
    }

    /// One sentence: the settings, what the GA found and where it stopped.
    fn describe(&self) -> String {
        let (o, g) = (&self.options, &self.options.ga);
        let scale = match o.scale {
            GeneScale::Linear => "linear",
            GeneScale::Log => "log10",
        };
        format!(
            "{scale} genes on [{:e}, {:e}], population {}, at most {} generations, crossover {}, mutation {}, seed {}: \
             Q = {:.6e}, R = {:.6e}, Q/R = {:.6e}, RMSE {:.3} N against {} on {} after {} generations and {} evaluations",
            g.initial_range.0,
            g.initial_range.1,
            g.population,
            g.generations,
            g.crossover_probability,
            g.mutation_probability,
            g.seed,
            self.process_noise,
            self.measurement_noise,
            self.ratio,
            self.objective,
            self.reference,
            self.recording,
            self.generations,
            self.evaluations
        )
    }
}

/// The forces of one evaluated recording, for plotting.
pub struct Traces<'a> {
    pub recording: &'a Recording,
    pub exact: &'a [f64],
    pub tuned: Vec<Estimate>,
}

/// The method's untuned filter on the models of `p`: Q = R = P0 = 1.
pub fn untuned(p: &EstimatorParams) -> EstimatorParams {
    EstimatorParams {
        process_noise: 1.0,
        measurement_noise: 1.0,
        initial_covariance: 1.0,
        ..*p
    }
}

/// Evaluates `tuned`, its untuned filter and, if given, the filter `method` the GA found with
/// the method's settings, on one recording against its exact clamp force.
///
/// # Errors
/// The recording has no `clamp_force` column.
pub fn evaluate<'a>(
    rec: &'a Recording,
    tuned: &EstimatorParams,
    method: Option<&EstimatorParams>,
    held_out: bool,
) -> Result<(Row, Traces<'a>), CalibrationError> {
    let exact = rec.require(Column::ClampForce)?;
    let with_tuned = estimate(rec, tuned);
    let with_untuned = estimate(rec, &untuned(tuned));
    let of =
        |e: &[Estimate], f: fn(&Estimate) -> f64| rmse(&e.iter().map(f).collect::<Vec<_>>(), exact);
    let method_settings = method.map(|p| of(&estimate(rec, p), |e| e.clamp_force));
    let (stiffness, torque_balance) = (
        of(&with_tuned, |e| e.stiffness),
        of(&with_tuned, |e| e.torque),
    );
    let (untuned, tuned_rmse) = (
        of(&with_untuned, |e| e.clamp_force),
        of(&with_tuned, |e| e.clamp_force),
    );
    let gain = |reference: f64| 100.0 * (1.0 - tuned_rmse / reference);
    let row = Row {
        recording: rec.origin().to_owned(),
        held_out,
        samples: rec.len(),
        stiffness,
        torque_balance,
        untuned,
        tuned: tuned_rmse,
        method_settings,
        improvement_vs_untuned: gain(untuned),
        improvement_vs_best_model: gain(stiffness.min(torque_balance)),
    };
    Ok((
        row,
        Traces {
            recording: rec,
            exact,
            tuned: with_tuned,
        },
    ))
}

impl Report {
    /// The table as Markdown.
    pub fn markdown(&self) -> String {
        let method = self.method_tuning.is_some();
        let mut out = String::from(
            "| recording | samples | stiffness model [N] | torque balance model [N] | untuned filter [N] | GA-tuned filter [N] |",
        );
        out += if method {
            " GA, method's settings [N] | vs untuned | vs better model |\n\
             | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"
        } else {
            " vs untuned | vs better model |\n\
             | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"
        };
        for r in &self.rows {
            let name = if r.held_out {
                format!("{} (held out)", r.recording)
            } else {
                r.recording.clone()
            };
            let _ = write!(
                out,
                "| {name} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                r.samples, r.stiffness, r.torque_balance, r.untuned, r.tuned,
            );
            if method {
                match r.method_settings {
                    Some(m) => _ = write!(out, " {m:.3} |"),
                    None => out += " |",
                }
            }
            let _ = writeln!(
                out,
                " {:+.2} % | {:+.2} % |",
                r.improvement_vs_untuned, r.improvement_vs_best_model
            );
        }
        let (t, u) = (&self.tuned, &self.untuned);
        let _ = writeln!(
            out,
            "\nRMSE against the exact clamp force. Untuned: Q = {}, R = {}, P0 = {}. GA-tuned: Q = {:.6e}, R = {:.6e}, \
             Q/R = {:.6e}, P0 = {}.",
            u.process_noise,
            u.measurement_noise,
            u.initial_covariance,
            t.process_noise,
            t.measurement_noise,
            t.process_noise / t.measurement_noise,
            t.initial_covariance
        );
        if let Some(candidates) = &self.candidates {
            let tried: Vec<String> = candidates
                .iter()
                .map(|c| {
                    format!(
                        "{} rad/s and {} rad/s: {:.3} N",
                        c.standstill_speed, c.bandwidth, c.tuned
                    )
                })
                .collect();
            let tb = &self.tuned;
            let _ = writeln!(
                out,
                "\nStandstill speed {} rad/s and differentiator bandwidth {} rad/s: the least GA-tuned RMSE on the tuning recording of {}.",
                tb.torque_balance.standstill_speed,
                tb.differentiator_bandwidth,
                tried.join(", ")
            );
        }
        if let Some(tuning) = &self.tuning {
            let _ = writeln!(out, "\nGA-tuned (baked): {}.", tuning.describe());
        }
        if let Some(m) = &self.method_tuning {
            let _ = writeln!(
                out,
                "\nGA, method's settings (not baked): {}.",
                m.describe()
            );
        }
        match &self.plant {
            Some(settings) if settings.is_empty() => {
                out += "\nVirtual bench plant: the default parameters.\n";
            }
            Some(settings) => {
                let _ = writeln!(
                    out,
                    "\nVirtual bench plant: the default parameters with {}.",
                    settings.join(", ")
                );
            }
            None => {}
        }
        out
    }

    /// Writes the table as Markdown and as JSON, atomically.
    ///
    /// # Errors
    /// [`CalibrationError::Io`] naming the file.
    pub fn write(&self, markdown: &Path, json: &Path) -> Result<(), CalibrationError> {
        write_atomic(markdown, |out| {
            std::io::Write::write_all(out, self.markdown().as_bytes())
        })
        .map_err(|e| CalibrationError::io(markdown, e))?;
        super::write_json(json, self)
    }
}

/// The font family of the plots' text: whatever TrueType font the system's font configuration
/// gives for it (plotters with its `ttf` feature, through fontconfig).
#[cfg(feature = "plots")]
pub const PLOT_FONT: &str = "sans-serif";

/// Plots the exact clamp force, both models and the tuned filter over `window` (seconds; the
/// whole recording if `None`) as a PNG, written atomically (feature `plots`).
///
/// # Errors
/// [`CalibrationError::Font`] if the system has no font for the text; otherwise
/// [`CalibrationError::Plot`] or [`CalibrationError::Io`] naming the file if drawing or
/// writing fails.
#[cfg(feature = "plots")]
pub fn plot(
    path: &Path,
    traces: &Traces,
    window: Option<(f64, f64)>,
) -> Result<(), CalibrationError> {
    // Without a font, plotters fails deep inside the drawing with a backend error that does
    // not say what is missing: look the font up first.
    FontDesc::new(FontFamily::from(PLOT_FONT), 24.0, FontStyle::Normal)
        .box_size("0")
        .map_err(|e| CalibrationError::Font {
            path: path.to_owned(),
            family: PLOT_FONT,
            source: Box::new(e),
        })?;
    let io = |e| CalibrationError::io(path, e);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let temp = tempfile::Builder::new()
        .prefix(".tmp-")
        .suffix(".png")
        .tempfile_in(dir)
        .map_err(io)?;
    draw(temp.path(), traces, window).map_err(|source| CalibrationError::Plot {
        path: path.to_owned(),
        source,
    })?;
    publish(temp, path).map_err(io)
}

/// A labelled, coloured line of `(time, force)` points.
#[cfg(feature = "plots")]
type Series<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

#[cfg(feature = "plots")]
fn draw(
    path: &Path,
    traces: &Traces,
    window: Option<(f64, f64)>,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let time = traces.recording.time();
    let (t0, t1) = window.unwrap_or((time[0], time[time.len() - 1]));
    let range: Vec<usize> = (0..time.len())
        .filter(|&k| time[k] >= t0 && time[k] <= t1)
        .collect();
    let series: [Series; 4] = [
        (
            "stiffness model, Eq. (14)",
            RGBColor(230, 159, 0),
            range
                .iter()
                .map(|&k| (time[k], traces.tuned[k].stiffness))
                .collect(),
        ),
        (
            "torque balance model, Eq. (8)-(10)",
            RGBColor(160, 160, 160),
            range
                .iter()
                .map(|&k| (time[k], traces.tuned[k].torque))
                .collect(),
        ),
        (
            "exact clamp force",
            BLACK,
            range.iter().map(|&k| (time[k], traces.exact[k])).collect(),
        ),
        (
            "GA-tuned Kalman filter",
            RGBColor(0, 114, 178),
            range
                .iter()
                .map(|&k| (time[k], traces.tuned[k].clamp_force))
                .collect(),
        ),
    ];
    // The y range of the exact force and the filter; the torque balance model's spikes are clipped.
    let (lo, hi) = series[2..]
        .iter()
        .flat_map(|s| s.2.iter().map(|p| p.1))
        .fold((0.0_f64, 1.0_f64), |(lo, hi), y| (lo.min(y), hi.max(y)));
    let root = BitMapBackend::new(path, (1400, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let caption = match window {
        Some(_) => format!("{}: {t0} s to {t1} s", traces.recording.origin()),
        None => traces.recording.origin().to_owned(),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, (PLOT_FONT, 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(t0..t1, (lo - 0.05 * (hi - lo))..(hi + 0.05 * (hi - lo)))?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("clamp force [N]")
        .draw()?;
    for (label, color, points) in series {
        let width = if label.starts_with("torque") { 1 } else { 2 };
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(width)))?
            .label(label)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}

#[cfg(all(test, feature = "plots"))]
mod tests {
    use super::*;
    use crate::virtual_bench::record;
    use plant::{PlantParams, Profile};

    /// The error and its sources, as `{:#}` of `anyhow` prints them.
    fn anyhow_like(e: &dyn std::error::Error) -> String {
        let mut text = e.to_string();
        let mut source = e.source();
        while let Some(s) = source {
            text += &format!(": {s}");
            source = s.source();
        }
        text
    }

    /// Needs a system font (see [`PLOT_FONT`]); without one, the error names it.
    #[test]
    fn plot_writes_a_png_atomically() {
        let p = EstimatorParams::DOCUMENTED;
        let rec = record(Profile::Panic, &PlantParams::default(), &p);
        let (_, traces) = evaluate(&rec, &p, None, true).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("panic.png");
        match plot(&path, &traces, Some((0.0, 1.0))) {
            Ok(()) => {
                let png = std::fs::read(&path).unwrap();
                assert_eq!(&png[1..4], b"PNG");
            }
            Err(e @ CalibrationError::Font { .. }) => {
                let message = e.to_string();
                assert!(message.contains("no sans-serif font found"), "{message}");
                println!("{:#}", anyhow_like(&e));
                assert!(!path.exists());
            }
            Err(e) => panic!("{e}"),
        }
        // No temporary file is left behind.
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            usize::from(path.exists())
        );
    }
}
