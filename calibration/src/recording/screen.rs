//! Samples of a log the estimator would not take as they are, screened by the estimator's own
//! rules before anything is fitted to them: an angle beyond `angle_limit` and a current beyond
//! `current_limit` (the estimator skips such a sample), a reference force beyond `force_limit`,
//! and an encoder spike: up to [`SPIKE_SAMPLES`] angles each outside the range of the samples
//! on either side of them by more than the motion `acceleration_limit` allows between those
//! (and the quantisation margin `angle_tolerance`), those two samples inside the range of their
//! own neighbours, which the FMU removes as a jump and its return. Each becomes NaN (the
//! estimator skips it, the reference leaves it out) and the [`LogReport`](super::LogReport)
//! counts them. Too many of them are refused: a column more than half beyond its limit is in
//! another unit, spikes everywhere are the encoder's resolution. A single spike of 50 rad in a
//! stepwise log, before: a3 0.105 instead of 4.93, a0 0.933 instead of 0, the filter's RMSE
//! 687 N instead of 384 N. Not screened: the first two and the last two samples, and a jump
//! that stays (lost counts look like motion the log's rate does not resolve, a held sample or
//! an encoder slower than the log).

use serde::{Deserialize, Serialize};

use emb_force::estimator::EstimatorParams;
use emb_force::fault::FaultParams;

use super::Column;

/// A spike spans at most this many samples (a garbled row or two).
const SPIKE_SAMPLES: usize = 3;
/// More spikes than this share of the samples, and more than [`MIN_REFUSED_SPIKES`], are the
/// encoder's resolution, not glitches.
const MAX_SPIKE_SHARE: f64 = 1e-3;
const MIN_REFUSED_SPIKES: usize = 10;
/// More samples of a column beyond its limit than this share are another unit (fewer, an
/// encoder's or a logger's sentinel values, are skipped).
const MAX_BEYOND_SHARE: f64 = 0.5;

/// The estimator's limits a log's samples are screened by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// `angle_limit`, `current_limit`, `force_limit`.
    pub angle: f64,
    pub current: f64,
    pub force: f64,
    /// The jump test's constants.
    pub fault: FaultParams,
}

impl Limits {
    /// The limits of the estimator `p`.
    pub fn of(p: &EstimatorParams) -> Self {
        Limits {
            angle: p.angle_limit,
            current: p.current_limit,
            force: p.force_limit,
            fault: p.fault,
        }
    }

    /// How far beyond the range of two samples the motion may go at `acceleration_limit` at a
    /// sample `before` and `after` periods `h` from them, with the quantisation margin [rad].
    fn margin(&self, before: usize, after: usize, h: f64) -> f64 {
        let (t, u) = (before as f64 * h, after as f64 * h);
        2.0 * self.fault.angle_tolerance + 0.5 * self.fault.acceleration_limit * t * u
    }

    /// How far sample `k` of `angle` is outside the range of samples `b` and `a` beyond
    /// [`Limits::margin`] (negative inside).
    fn excess(&self, angle: &[f64], (b, k, a): (usize, usize, usize), h: f64) -> f64 {
        let (lo, hi) = (angle[b].min(angle[a]), angle[b].max(angle[a]));
        (angle[k] - hi).max(lo - angle[k]) - self.margin(k - b, a - k, h)
    }

    /// `samples`: indices into `angle` of a candidate spike (1 to [`SPIKE_SAMPLES`] samples)
    /// with the two samples before it and the two after it. Its least excess beyond the range
    /// of the samples either side, if each of its samples is outside that range and those two
    /// are inside the range of their own neighbours (in a fast motion a spike would end or
    /// begin a range that leaves good samples outside).
    fn spike(&self, angle: &[f64], samples: &[usize], h: f64) -> Option<f64> {
        let [kept, before, .., after, next] = *samples else {
            return None;
        };
        let excess = samples[2..samples.len() - 2]
            .iter()
            .map(|&k| self.excess(angle, (before, k, after), h))
            .fold(f64::INFINITY, f64::min);
        (excess > 0.0
            && self.excess(angle, (before, after, next), h) <= 0.0
            && self.excess(angle, (kept, before, after), h) <= 0.0)
            .then_some(excess)
    }
}

impl Default for Limits {
    fn default() -> Self {
        Limits::of(&EstimatorParams::DOCUMENTED)
    }
}

/// Samples of a column screened out (made NaN) for one reason.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Implausible {
    /// The recording's column name.
    pub column: String,
    /// Why, with the limit.
    pub reason: String,
    pub count: usize,
    /// Time [s] and value of the first.
    pub first_time: f64,
    pub first_value: f64,
}

/// Why a log is refused: most of a column beyond its limit, or spikes everywhere.
pub(super) enum Refusal {
    Beyond {
        column: Column,
        count: usize,
        limit: &'static str,
    },
    Spikes {
        count: usize,
    },
}

/// Screens the columns `out` (on the grid of period `h`, starting at `t0`) in place.
pub(super) fn screen(
    out: &mut [Option<Vec<f64>>; Column::COUNT],
    h: f64,
    t0: f64,
    limits: &Limits,
) -> Result<Vec<Implausible>, Refusal> {
    let mut found = Vec::new();
    let mut note = |column: Column, reason: String, hits: &[(usize, f64)]| {
        if let Some(&(k, value)) = hits.first() {
            found.push(Implausible {
                column: column.name().to_owned(),
                reason,
                count: hits.len(),
                first_time: t0 + k as f64 * h,
                first_value: value,
            });
        }
    };
    for (column, limit, name) in [
        (Column::MotorAngle, limits.angle, "angle_limit"),
        (Column::MotorCurrentQ, limits.current, "current_limit"),
        (Column::ClampForce, limits.force, "force_limit"),
        (Column::ClampForceSensor, limits.force, "force_limit"),
    ] {
        if let Some(values) = out[column as usize].as_mut() {
            let hits = beyond(values, limit);
            if hits.len() as f64 > MAX_BEYOND_SHARE * values.len() as f64 {
                return Err(Refusal::Beyond {
                    column,
                    count: hits.len(),
                    limit: name,
                });
            }
            note(column, format!("beyond {name} {limit:e}"), &hits);
        }
    }
    if let Some(angle) = out[Column::MotorAngle as usize].as_mut() {
        let (hits, spikes) = spikes(angle, h, limits);
        if spikes > MIN_REFUSED_SPIKES && spikes as f64 > MAX_SPIKE_SHARE * angle.len() as f64 {
            return Err(Refusal::Spikes { count: spikes });
        }
        note(
            Column::MotorAngle,
            format!(
                "in spikes: off the range of the samples around them by more than acceleration_limit and angle_tolerance allow ({:.3} rad one period either side)",
                limits.margin(1, 1, h)
            ),
            &hits,
        );
    }
    Ok(found)
}

/// Makes the samples beyond `limit` NaN; their index and value.
fn beyond(values: &mut [f64], limit: f64) -> Vec<(usize, f64)> {
    let mut hits = Vec::new();
    for (k, v) in values.iter_mut().enumerate() {
        if v.abs() > limit {
            hits.push((k, *v));
            *v = f64::NAN;
        }
    }
    hits
}

/// Makes the encoder spikes NaN ([`Limits::spike`]), the farthest outside first, so that a
/// good sample beside a spike of two or three samples is not taken for one; the first two and
/// the last two finite samples are not judged (a check would be missing). Their indices and
/// values, and the number of spikes; the search stops beyond the number that is refused.
fn spikes(angle: &mut [f64], h: f64, limits: &Limits) -> (Vec<(usize, f64)>, usize) {
    let refused = MIN_REFUSED_SPIKES.max((MAX_SPIKE_SHARE * angle.len() as f64) as usize);
    let (mut hits, mut spikes) = (Vec::new(), 0);
    while spikes <= refused {
        let finite: Vec<usize> = (0..angle.len()).filter(|&k| angle[k].is_finite()).collect();
        let mut found: Vec<(f64, usize, usize)> = (1..=SPIKE_SAMPLES)
            .flat_map(|m| (0..(finite.len() + 1).saturating_sub(m + 4)).map(move |i| (i, m)))
            .filter_map(|(i, m)| {
                let excess = limits.spike(angle, &finite[i..i + m + 4], h)?;
                Some((excess, i, m))
            })
            .collect();
        if found.is_empty() {
            break;
        }
        // Per round, the spikes whose samples and neighbours no farther one uses.
        found.sort_by(|a, b| b.0.total_cmp(&a.0));
        let mut used = vec![false; finite.len()];
        for (_, i, m) in found {
            if used[i..i + m + 4].iter().any(|&u| u) {
                continue;
            }
            used[i..i + m + 4].fill(true);
            for &k in &finite[i + 2..i + m + 2] {
                hits.push((k, angle[k]));
                angle[k] = f64::NAN;
            }
            spikes += 1;
        }
    }
    hits.sort_by_key(|&(k, _)| k);
    (hits, spikes)
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: f64 = 2e-4;

    /// An apply at 300 rad/s on 0.01 rad counts.
    fn motion(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| (300.0 * k as f64 * H / 0.01).round() * 0.01)
            .collect()
    }

    fn screened(angle: Vec<f64>) -> Result<(Vec<f64>, Vec<Implausible>), Refusal> {
        let mut out: [Option<Vec<f64>>; Column::COUNT] = Default::default();
        out[Column::MotorAngle as usize] = Some(angle);
        let found = screen(&mut out, H, 0.0, &Limits::default())?;
        Ok((out[Column::MotorAngle as usize].take().unwrap(), found))
    }

    fn nan(angle: &[f64]) -> Vec<usize> {
        (0..angle.len()).filter(|&k| angle[k].is_nan()).collect()
    }

    #[test]
    fn a_spike_of_one_to_three_samples_is_skipped_and_counted() {
        for width in [1, 2, 3] {
            let mut angle = motion(2000);
            angle[1000..1000 + width]
                .iter_mut()
                .for_each(|a| *a -= 50.0);
            // Next to a NaN, and with the angle at half the row rate, as well.
            angle[1500] = f64::NAN;
            angle[1501] += 10.0;
            for k in (1700..1800).step_by(2) {
                angle[k] = f64::NAN;
            }
            angle[1751] += 2.0;
            let (angle, found) = screened(angle).unwrap_or_else(|_| panic!("refused"));
            let mut expected: Vec<usize> = (1000..1000 + width).collect();
            expected.extend([1500, 1501]);
            expected.extend((1700..1800).step_by(2));
            expected.push(1751);
            expected.sort_unstable();
            assert_eq!(nan(&angle), expected);
            assert_eq!((found.len(), found[0].count), (1, width + 2));
            assert_eq!(found[0].first_time, 1000.0 * H);
        }
    }

    #[test]
    fn a_spike_in_a_fast_motion_is_the_one_skipped() {
        // At 400-1500 rad/s, 0.2 and 1 ms, either way: +-50 rad at one sample, and a pair of
        // opposite signs (the first version skipped good samples before such a spike and kept
        // it, and kept the pair's second); +-1 rad at 0.2 ms (at 1 ms and 800 rad/s, about a
        // sample's motion, it is taken for its neighbour).
        for (h, speed) in [(2e-4, 400.0), (2e-4, 800.0), (2e-4, 1500.0), (1e-3, 800.0)] {
            let small: &[[f64; 2]] = if h < 1e-3 {
                &[[1.0, 0.0], [-1.0, 0.0]]
            } else {
                &[]
            };
            for &spike in [[50.0, 0.0], [-50.0, 0.0], [50.0, -50.0]]
                .iter()
                .chain(small)
            {
                for way in [1.0, -1.0] {
                    let mut angle: Vec<f64> = (0..200)
                        .map(|k| 40.0 + way * speed * h * k as f64)
                        .collect();
                    angle[100] += spike[0];
                    angle[101] += spike[1];
                    let mut out: [Option<Vec<f64>>; Column::COUNT] = Default::default();
                    out[Column::MotorAngle as usize] = Some(angle);
                    let found = screen(&mut out, h, 0.0, &Limits::default());
                    let angle = out[Column::MotorAngle as usize].take().unwrap();
                    let expected: Vec<usize> = if spike[1] == 0.0 {
                        vec![100]
                    } else {
                        vec![100, 101]
                    };
                    assert!(found.is_ok(), "{h} {speed} {spike:?}");
                    assert_eq!(nan(&angle), expected, "{h} {speed} {spike:?} {way}");
                }
            }
        }
    }

    #[test]
    fn spikes_of_one_to_three_samples_at_any_speed_are_the_ones_skipped() {
        // ±50 rad at 0-2000 rad/s, 0.2-2 ms, either way, near the ends and in the middle. Taken
        // in the log's order, 430 of these 9,184 went wrong: between about one and two margins
        // of motion per sample (330-380 rad/s at 0.2 ms, 160-460 rad/s at 1 ms) a good sample
        // beside a spike of two or three was skipped and the spike (or part of it) kept.
        let mut wrong = Vec::new();
        for h in [2e-4, 5e-4, 1e-3, 2e-3] {
            for speed in (0..=40).map(|i| 50.0 * f64::from(i)) {
                for (width, spike, way) in (1..=3).flat_map(|w| {
                    [
                        (w, 50.0, 1.0),
                        (w, 50.0, -1.0),
                        (w, -50.0, 1.0),
                        (w, -50.0, -1.0),
                    ]
                }) {
                    for at in [2, 3, 30, 55, 56]
                        .into_iter()
                        .filter(|&at| at + width <= 58)
                    {
                        let mut angle: Vec<f64> =
                            (0..60).map(|k| 40.0 + way * speed * h * k as f64).collect();
                        angle[at..at + width].iter_mut().for_each(|a| *a += spike);
                        let mut out: [Option<Vec<f64>>; Column::COUNT] = Default::default();
                        out[Column::MotorAngle as usize] = Some(angle);
                        assert!(screen(&mut out, h, 0.0, &Limits::default()).is_ok());
                        let got = nan(out[Column::MotorAngle as usize].as_ref().unwrap());
                        if got != (at..at + width).collect::<Vec<_>>() {
                            wrong.push((h, speed, width, spike, way, at, got));
                        }
                    }
                }
            }
        }
        assert!(
            wrong.is_empty(),
            "{} wrong: {:?}",
            wrong.len(),
            &wrong[..wrong.len().min(5)]
        );
    }

    #[test]
    fn a_spike_before_a_stop_leaves_its_neighbour() {
        // 800 rad/s stopping two samples after a spike: the skipped spike is no bracket (taken
        // as one, the sample after it was outside the stop's range and skipped too).
        for spike in [50.0, -50.0] {
            let mut angle: Vec<f64> = (0..200).map(|k| 0.16 * k.min(102) as f64).collect();
            angle[100] += spike;
            let (angle, _) = screened(angle).unwrap_or_else(|_| panic!("refused"));
            assert_eq!(nan(&angle), [100], "{spike}");
        }
    }

    #[test]
    fn a_three_sample_spike_is_skipped_whole_and_the_ends_leave_their_neighbours() {
        // Its first sample skipped alone, its middle was kept (the sample kept before a spike
        // was taken from the pass's start).
        let mut angle = vec![40.0; 40];
        angle[15] += 50.0;
        angle[16] += 20.0;
        angle[17] += 50.0;
        assert_eq!(
            nan(&screened(angle).unwrap_or_else(|_| panic!()).0),
            [15, 16, 17]
        );
        // A spike on the first or the last sample at 350 rad/s: not judged, and its good
        // neighbours left (they were skipped instead).
        let motion: Vec<f64> = (0..40).map(|k| 40.0 + 350.0 * H * k as f64).collect();
        for (k, spike) in [(0, 50.0), (39, -50.0)] {
            let mut angle = motion.clone();
            angle[k] += spike;
            let angle = screened(angle).unwrap_or_else(|_| panic!()).0;
            assert!(nan(&angle).is_empty(), "{k}: {:?}", nan(&angle));
        }
    }

    #[test]
    fn held_samples_stairs_stops_reversals_and_jumps_are_no_spikes() {
        let mut cases: Vec<Vec<f64>> = Vec::new();
        // A held sample at 1000 rad/s; an encoder at a fifth of the log's rate at 1000 rad/s;
        // a stop from 400 rad/s within a sample; reversals at 0.8 x the acceleration limit on
        // 0.03 rad counts; a jump of 1 rad that stays; a 0.05 rad blip at rest.
        let fast: Vec<f64> = (0..2000).map(|k| 0.2 * k as f64).collect();
        let mut held = fast.clone();
        held[1000] = held[999];
        cases.push(held);
        cases.push((0..2000).map(|k| 0.2 * (k / 5 * 5) as f64).collect());
        cases.push((0..2000).map(|k| 0.08 * k.min(1000) as f64).collect());
        cases.push(
            (0..4000)
                .map(|k| ((20.0 * (90.0 * k as f64 * H).sin()) / 0.03).round() * 0.03)
                .collect(),
        );
        let mut jump = motion(2000);
        jump[1000..].iter_mut().for_each(|a| *a += 1.0);
        cases.push(jump);
        let mut blip = vec![3.0; 2000];
        blip[1000] = 3.05;
        cases.push(blip);
        for (i, angle) in cases.into_iter().enumerate() {
            let (angle, found) = screened(angle).unwrap_or_else(|_| panic!("case {i} refused"));
            assert!(
                found.is_empty() && nan(&angle).is_empty(),
                "case {i}: {found:?}"
            );
        }
    }

    #[test]
    fn values_beyond_the_limits_are_skipped_and_a_column_mostly_beyond_is_refused() {
        let mut out: [Option<Vec<f64>>; Column::COUNT] = Default::default();
        let mut angle = motion(200);
        angle[50] = 1e300;
        out[Column::MotorAngle as usize] = Some(angle);
        let mut current = vec![1.0; 200];
        current[1] = -250.0;
        out[Column::MotorCurrentQ as usize] = Some(current);
        let mut force = vec![0.0; 200];
        force[0] = 2e5;
        out[Column::ClampForceSensor as usize] = Some(force);
        let found = screen(&mut out, H, 0.0, &Limits::default()).unwrap_or_else(|_| panic!());
        let counts: Vec<(&str, usize, f64)> = found
            .iter()
            .map(|i| (i.column.as_str(), i.count, i.first_value))
            .collect();
        // Once each: the spike test does not count the NaN again.
        assert_eq!(
            counts,
            [
                ("motor_angle", 1, 1e300),
                ("motor_current_q", 1, -250.0),
                ("clamp_force_sensor", 1, 2e5)
            ]
        );
        assert!(out[Column::MotorCurrentQ as usize].as_ref().unwrap()[1].is_nan());
        // A current logged in mA: most samples beyond.
        out[Column::MotorCurrentQ as usize] =
            Some((0..200).map(|k| 1500.0 + 10.0 * k as f64).collect());
        assert!(matches!(
            screen(&mut out, H, 0.0, &Limits::default()),
            Err(Refusal::Beyond {
                column: Column::MotorCurrentQ,
                count: 200,
                ..
            })
        ));
    }

    #[test]
    fn spikes_everywhere_are_the_encoders_resolution() {
        let spiky = |n: usize| {
            (0..n)
                .map(|k| if k % 500 == 250 { 5.0 } else { 0.0 })
                .collect()
        };
        assert!(matches!(
            screened(spiky(8000)),
            Err(Refusal::Spikes { count: 16 })
        ));
        // A short log with a few is not refused.
        assert!(screened(spiky(2000)).is_ok());
    }
}
