//! Samples of a log the estimator would not take as they are, screened by the estimator's own
//! rules before anything is fitted to them: an angle beyond `angle_limit` and a current beyond
//! `current_limit` (the estimator skips such a sample), a reference force beyond `force_limit`,
//! and an encoder spike, an angle off the motion before and after it by more than the fault
//! detector's jump bound (`acceleration_limit`, `angle_tolerance`), which the FMU removes as a
//! jump and its return. Each becomes NaN (the estimator skips it, the reference leaves it out)
//! and the [`LogReport`](super::LogReport) counts them. An encoder jump that stays is refused:
//! lost counts cannot be told from motion. A single spike of 50 rad in a stepwise log, before:
//! a3 0.105 instead of 4.93, a0 0.933 instead of 0, the filter's RMSE 687 N instead of 384 N.

use serde::{Deserialize, Serialize};

use emb_force::estimator::EstimatorParams;
use emb_force::fault::FaultParams;

use super::Column;

/// A spike spans at most this many samples (a garbled row or two).
const SPIKE_SAMPLES: usize = 3;
/// More spikes than this share of the samples are the encoder's resolution, not glitches.
const MAX_SPIKE_SHARE: f64 = 1e-3;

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

    /// The largest |angle - extrapolation| `m + 1` periods `h` after the last two samples: the
    /// fault detector's jump bound for `m = 0`, wider by the quantisation margin and the
    /// acceleration over the longer reach.
    fn reach(&self, m: usize, h: f64) -> f64 {
        let steps = (m + 1) as f64;
        self.fault.jump_bound(h)
            + self.fault.angle_tolerance * m as f64
            + self.fault.acceleration_limit * (steps * steps - 1.0) * h * h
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

/// Why a log is refused: an encoder jump that stays (at `sample`, by `size` rad), or spikes on
/// `count` samples, too many for glitches.
pub(super) enum Refusal {
    Jump { sample: usize, size: f64 },
    Spikes { count: usize, bound: f64 },
}

/// Screens the columns `out` (on the grid of period `h`, starting at `t0`) in place.
pub(super) fn screen(
    out: &mut [Option<Vec<f64>>; Column::COUNT],
    h: f64,
    t0: f64,
    limits: &Limits,
) -> Result<Vec<Implausible>, Refusal> {
    let mut found = Vec::new();
    let mut note = |column: Column, reason: String, hits: Vec<(usize, f64)>| {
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
            note(column, format!("beyond {name} {limit:e}"), hits);
        }
    }
    if let Some(angle) = out[Column::MotorAngle as usize].as_mut() {
        let hits = spikes(angle, h, limits)?;
        if hits.len() as f64 > MAX_SPIKE_SHARE * angle.len() as f64 {
            return Err(Refusal::Spikes {
                count: hits.len(),
                bound: limits.fault.jump_bound(h),
            });
        }
        let bound = limits.fault.jump_bound(h);
        note(
            Column::MotorAngle,
            format!("a spike: off the motion before and after it by more than the jump bound {bound:.3} rad"),
            hits,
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

/// Makes the encoder spikes NaN: a sample beyond the jump bound from the motion of the two
/// before it, followed within [`SPIKE_SAMPLES`] by one back on that motion and off the jumped
/// level's; their index and value. One that goes on from the jumped level is a jump.
fn spikes(angle: &mut [f64], h: f64, limits: &Limits) -> Result<Vec<(usize, f64)>, Refusal> {
    let mut hits = Vec::new();
    let mut k = 2;
    while k < angle.len() {
        let (before, last, now) = (angle[k - 2], angle[k - 1], angle[k]);
        let speed = last - before;
        let excess = now - (last + speed);
        // A NaN sample among the three is no excess.
        if excess.is_nan() || excess.abs() <= limits.reach(0, h) {
            k += 1;
            continue;
        }
        // `m + 1` periods after `last`: on its motion, or on the jumped level's.
        let on = |m: usize, a: f64| {
            let steps = (m + 1) as f64;
            (
                (a - (last + steps * speed)).abs() <= limits.reach(m, h),
                (a - (now + m as f64 * speed)).abs() <= limits.reach(m, h),
            )
        };
        let back = (1..=SPIKE_SAMPLES)
            .take_while(|m| k + m < angle.len())
            .find(|&m| angle[k + m].is_finite() && on(m, angle[k + m]) == (true, false));
        if let Some(m) = back {
            for (j, a) in angle.iter_mut().enumerate().skip(k).take(m) {
                hits.push((j, *a));
                *a = f64::NAN;
            }
            k += m;
        } else if angle
            .get(k + 1)
            .is_some_and(|&a| a.is_finite() && on(1, a) == (false, true))
        {
            return Err(Refusal::Jump {
                sample: k,
                size: excess,
            });
        } else {
            k += 1;
        }
    }
    Ok(hits)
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

    #[test]
    fn a_spike_of_one_or_two_samples_is_skipped_and_counted() {
        for width in [1, 2] {
            let mut angle = motion(2000);
            angle[1000..1000 + width]
                .iter_mut()
                .for_each(|a| *a += 50.0);
            let (angle, found) = screened(angle).unwrap_or_else(|_| panic!("refused"));
            let nan: Vec<usize> = (0..angle.len()).filter(|&k| angle[k].is_nan()).collect();
            assert_eq!(nan, (1000..1000 + width).collect::<Vec<_>>());
            assert_eq!((found.len(), found[0].count), (1, width));
            assert_eq!(found[0].first_time, 1000.0 * H);
        }
    }

    #[test]
    fn a_jump_that_stays_is_refused_at_its_sample() {
        let mut angle = motion(2000);
        angle[1000..].iter_mut().for_each(|a| *a += 1.0);
        match screened(angle) {
            Err(Refusal::Jump { sample, size }) => {
                assert_eq!(sample, 1000);
                assert!((size - 1.0).abs() < 0.02, "{size}");
            }
            _ => panic!("not refused"),
        }
    }

    #[test]
    fn quantised_motion_stops_and_limits() {
        // Reversals at 0.8 x the acceleration limit on 0.03 rad counts, a NaN: nothing screened.
        let mut angle: Vec<f64> = (0..4000)
            .map(|k| ((20.0 * (90.0 * k as f64 * H).sin()) / 0.03).round() * 0.03)
            .collect();
        angle[3000] = f64::NAN;
        let (_, found) = screened(angle).unwrap_or_else(|_| panic!("refused"));
        assert!(found.is_empty(), "{found:?}");
        // Beyond the limits: NaN, once each, the spike test not counting them again.
        let mut out: [Option<Vec<f64>>; Column::COUNT] = Default::default();
        let mut angle = motion(100);
        angle[50] = 1e300;
        out[Column::MotorAngle as usize] = Some(angle);
        out[Column::MotorCurrentQ as usize] = Some(vec![1.0, -250.0, 3.0]);
        out[Column::ClampForceSensor as usize] = Some(vec![2e5, 0.0]);
        let found = screen(&mut out, H, 0.0, &Limits::default()).unwrap_or_else(|_| panic!());
        let counts: Vec<(&str, usize, f64)> = found
            .iter()
            .map(|i| (i.column.as_str(), i.count, i.first_value))
            .collect();
        assert_eq!(
            counts,
            [
                ("motor_angle", 1, 1e300),
                ("motor_current_q", 1, -250.0),
                ("clamp_force_sensor", 1, 2e5)
            ]
        );
        assert!(out[Column::MotorCurrentQ as usize].as_ref().unwrap()[1].is_nan());
    }

    #[test]
    fn spikes_everywhere_are_the_encoders_resolution() {
        let angle: Vec<f64> = (0..4000)
            .map(|k| if k % 500 == 250 { 5.0 } else { 0.0 })
            .collect();
        assert!(matches!(
            screened(angle),
            Err(Refusal::Spikes { count: 8, .. })
        ));
    }
}
