//! Sensor faults injected into the readings: what the controller and an estimator see, the
//! true physics untouched.
//!
//! One fault per run ([`PlantParams::fault_kind`]), active on \[`fault_start`, `fault_start` +
//! `fault_duration`) of the reading's grid time. When it clears every kind reads the true
//! signal again, except the encoder jump: a lost count does not come back, so the jump stays
//! in the reported angle for the rest of the run. A stuck sensor holds the last reading
//! before the onset. The force-sensor faults reach the plant's own force loop (with
//! `feedback_source = 0`); the current faults its current loop, the encoder faults its speed
//! observer and clearance loop. A NaN current never reaches the controller: it holds the
//! last finite reading, as an ECU that checks its samples would.

use serde::{Deserialize, Serialize};

use crate::params::PlantParams;
use crate::sensors::Readings;

/// The kinds of injected fault, by their code in [`PlantParams::fault_kind`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaultKind {
    #[default]
    None = 0,
    /// The current reading holds its last value before the onset.
    CurrentStuck = 1,
    /// `fault_magnitude` \[A\] added to the current reading.
    CurrentOffset = 2,
    /// The current reading multiplied by `fault_magnitude` \[1\].
    CurrentGain = 3,
    /// The current reading is NaN.
    CurrentNan = 4,
    /// The current reading is 0.
    CurrentZero = 5,
    /// `fault_magnitude` \[rad\] added to the angle from the onset on, for good.
    EncoderJump = 6,
    /// The angle reading holds its last value before the onset.
    EncoderStuck = 7,
    /// The force reading holds its last value before the onset.
    ForceStuck = 8,
    /// `fault_magnitude` \[N\] added to the force reading.
    ForceOffset = 9,
}

impl FaultKind {
    /// Every kind, in code order.
    pub const ALL: [FaultKind; 10] = [
        FaultKind::None,
        FaultKind::CurrentStuck,
        FaultKind::CurrentOffset,
        FaultKind::CurrentGain,
        FaultKind::CurrentNan,
        FaultKind::CurrentZero,
        FaultKind::EncoderJump,
        FaultKind::EncoderStuck,
        FaultKind::ForceStuck,
        FaultKind::ForceOffset,
    ];

    /// The kind of a code; an unknown code is no fault.
    pub fn from_code(code: u32) -> FaultKind {
        usize::try_from(code)
            .ok()
            .and_then(|i| FaultKind::ALL.get(i).copied())
            .unwrap_or_default()
    }
}

/// The injector's state: the last reading before the onset, which a stuck sensor holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Injector {
    held: Readings,
}

impl Injector {
    /// The last reading before the onset (while no fault is active, the last reading).
    pub(crate) fn held(&self) -> &Readings {
        &self.held
    }

    /// The readings at grid time `t` with the fault of `p` applied to the true readings `r`.
    #[inline]
    pub(crate) fn apply(&mut self, p: &PlantParams, t: f64, r: Readings) -> Readings {
        let kind = FaultKind::from_code(p.fault_kind);
        let started = t >= p.fault_start;
        let active = started && t < p.fault_start + p.fault_duration;
        let m = p.fault_magnitude;
        let mut out = r;
        match kind {
            FaultKind::EncoderJump if started => out.angle += m,
            _ if !active => {}
            FaultKind::None | FaultKind::EncoderJump => {}
            FaultKind::CurrentStuck => out.current = self.held.current,
            FaultKind::CurrentOffset => out.current += m,
            FaultKind::CurrentGain => out.current *= m,
            FaultKind::CurrentNan => out.current = f64::NAN,
            FaultKind::CurrentZero => out.current = 0.0,
            FaultKind::EncoderStuck => out.angle = self.held.angle,
            FaultKind::ForceStuck => out.force = self.held.force,
            FaultKind::ForceOffset => out.force += m,
        }
        if !active {
            self.held = out;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(k: u32) -> Readings {
        let x = f64::from(k);
        Readings {
            angle: 20.0 + x,
            current: 2.0 + x,
            force: 1000.0 + x,
        }
    }

    /// Each kind on [1, 3) of a grid 0, 1, 2, 3, 4 changes its signal only, by its magnitude;
    /// only the jump outlasts the window.
    #[test]
    fn every_kind_changes_its_signal_in_its_window() {
        for kind in FaultKind::ALL {
            assert_eq!(FaultKind::from_code(kind as u32), kind);
            let p = PlantParams {
                fault_kind: kind as u32,
                fault_start: 1.0,
                fault_duration: 2.0,
                fault_magnitude: 1.5,
                ..PlantParams::default()
            };
            let mut injector = Injector::default();
            for k in 0..5 {
                let (r, out) = (reading(k), injector.apply(&p, f64::from(k), reading(k)));
                let active = (1..3).contains(&k);
                let expected = match kind {
                    FaultKind::CurrentStuck if active => (r.angle, 2.0, r.force),
                    FaultKind::CurrentOffset if active => (r.angle, r.current + 1.5, r.force),
                    FaultKind::CurrentGain if active => (r.angle, r.current * 1.5, r.force),
                    FaultKind::CurrentZero if active => (r.angle, 0.0, r.force),
                    FaultKind::EncoderJump if k >= 1 => (r.angle + 1.5, r.current, r.force),
                    FaultKind::EncoderStuck if active => (20.0, r.current, r.force),
                    FaultKind::ForceStuck if active => (r.angle, r.current, 1000.0),
                    FaultKind::ForceOffset if active => (r.angle, r.current, r.force + 1.5),
                    _ => (r.angle, r.current, r.force),
                };
                if kind == FaultKind::CurrentNan && active {
                    assert!(out.current.is_nan() && out.angle == r.angle && out.force == r.force);
                } else {
                    assert_eq!(
                        (out.angle, out.current, out.force),
                        expected,
                        "{kind:?} {k}"
                    );
                }
            }
        }
        assert_eq!(FaultKind::from_code(10), FaultKind::None);
    }
}
