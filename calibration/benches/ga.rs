//! One GA run with the method's settings (population 40, 20 generations, Section V.B) tuning Q
//! and R on the 160,000-sample stepwise recording of the virtual bench: the models' outputs once, then the
//! Kalman recursion per evaluation. Prints the evaluations per second of the measured run.

use std::time::Instant;

use calibration::identify::identify;
use calibration::tune::{run_ga, ModelOutputs, TuneOptions};
use calibration::virtual_bench::record;
use calibration::Reference;
use criterion::{criterion_group, criterion_main, Criterion};
use emb_force::estimator::EstimatorParams;
use plant::{PlantParams, Profile};

fn ga(c: &mut Criterion) {
    let (plant, base) = (PlantParams::default(), EstimatorParams::DOCUMENTED);
    let stepwise = record(Profile::Stepwise, &plant, &base);
    let params = identify(
        &stepwise,
        &record(Profile::Ramp, &plant, &base),
        &base,
        Reference::Sensor,
    )
    .unwrap()
    .params;
    let options = TuneOptions::default();
    let once = || {
        let models = ModelOutputs::new(&stepwise, &params);
        run_ga(
            &models,
            &stepwise,
            &params,
            Reference::Sensor,
            &options,
            |_| {},
        )
        .unwrap()
    };
    let start = Instant::now();
    let evaluations = once().evaluations;
    let wall = start.elapsed().as_secs_f64();
    println!(
        "one GA run: {evaluations} evaluations of {} samples in {:.1} ms, {:.0} evaluations/s on {} threads",
        stepwise.len(),
        1e3 * wall,
        evaluations as f64 / wall,
        rayon::current_num_threads()
    );
    let mut group = c.benchmark_group("ga");
    group.sample_size(10);
    group.bench_function("method settings, 160,000 samples", |b| b.iter(once));
    group.finish();
}

criterion_group!(benches, ga);
criterion_main!(benches);
