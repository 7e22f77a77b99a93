//! Cost of the plant alone: the 32 s stepwise profile at the bench's 0.2 ms communication step
//! (3.2 M internal steps), best of five runs; prints the time per run and per internal step.
//!
//!     cargo run --release -p plant --example step_cost

use plant::profiles::SAMPLE_INTERVAL;
use plant::{Inputs, Plant, PlantParams, Profile};
use std::time::Instant;

fn main() {
    let profile = Profile::Stepwise;
    let n = profile.sample_count();
    let mut best = f64::INFINITY;
    let mut checksum = 0.0;
    for _ in 0..5 {
        let start = Instant::now();
        let mut plant = Plant::new(PlantParams::default());
        for k in 0..n {
            let inputs = Inputs {
                force_demand: profile.demand(k as f64 * SAMPLE_INTERVAL),
                ..Inputs::default()
            };
            plant.advance((k + 1) as f64 * SAMPLE_INTERVAL, &inputs);
            checksum += plant.outputs().clamp_force_sensor;
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    let steps = (profile.duration() / PlantParams::default().dt).round();
    println!(
        "plant alone, {profile} ({} s, {steps} internal steps): {:.3} s per run, {:.1} ns per internal step (checksum {checksum:.6e})",
        profile.duration(),
        best,
        best / steps * 1e9
    );
}
