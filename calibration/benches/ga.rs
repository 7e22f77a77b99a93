//! One GA run with the method's settings (population 40, 20 generations, Section V.B) tuning Q
//! and R on the 160,000-sample stepwise recording of the virtual bench: the models' outputs
//! once, then the Kalman recursion per evaluation, by the vector kernel and by the `fuse`
//! reference. Prints the median of a few runs of each and their ratio, measured in the same run,
//! before criterion measures both.

use std::time::Instant;

use calibration::identify::identify;
use calibration::tune::{run_ga, Kernel, ModelOutputs, TuneOptions};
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
    let once = |kernel| {
        let models = ModelOutputs::new(&stepwise, &params);
        run_ga(
            &models,
            &stepwise,
            &params,
            Reference::Sensor,
            &options,
            kernel,
            |_| {},
        )
        .unwrap()
    };
    let median = |kernel| {
        let mut times: Vec<f64> = (0..5)
            .map(|_| {
                let start = Instant::now();
                once(kernel);
                start.elapsed().as_secs_f64()
            })
            .collect();
        times.sort_by(f64::total_cmp);
        times[2]
    };
    let (fuse, vector) = (median(Kernel::Fuse), median(Kernel::Vector));
    println!(
        "one GA run ({} evaluations of {} samples, {} threads), median of 5: vector {:.2} ms, fuse {:.2} ms, ratio {:.3}",
        once(Kernel::Vector).evaluations,
        stepwise.len(),
        rayon::current_num_threads(),
        1e3 * vector,
        1e3 * fuse,
        vector / fuse
    );
    let mut group = c.benchmark_group("ga");
    group.sample_size(10);
    group.bench_function("method settings, 160,000 samples, vector", |b| {
        b.iter(|| once(Kernel::Vector))
    });
    group.bench_function("method settings, 160,000 samples, fuse", |b| {
        b.iter(|| once(Kernel::Fuse))
    });
    group.finish();
}

criterion_group!(benches, ga);
criterion_main!(benches);
