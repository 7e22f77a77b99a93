//! Cost of one estimator update (Eq. 14, 8-10, 15-21 for one 0.2 ms sample; also in the
//! adaptive mode), of one
//! `fmi2DoStep` of 0.2 ms through the exported C API (alone and after `fmi2SetReal` of both
//! inputs; in either `estimator_mode`, the fault detector on as shipped: held inputs are a
//! stuck current sensor after 5 ms), and of 32 s of native plant + estimator co-simulation (the virtual bench, no FMI).
//! Before criterion measures each, a quick median of its own is printed with its ratio to the
//! native estimator update (or, for the co-simulation, to 32 s of real time), measured in the
//! same run.

use std::hint::black_box;
use std::time::Instant;

use calibration::virtual_bench::record;
use criterion::{criterion_group, criterion_main, Criterion};
use emb_force::estimator::{EstimatorParams, VirtualSensor};
use estimator_fmu::EstimatorFmu;
use fmi2::api;
use fmi2::ffi::{CallbackFunctions, CO_SIMULATION};
use plant::{PlantParams, Profile};

/// Encoder angle and current at sample `k`: a continuous apply/release motion (a jump in the
/// angle would make the torque model's acceleration, and the fused estimate, diverge).
fn inputs(k: u64) -> (f64, f64) {
    (
        16.0 + 10.0 * (k as f64 * 2e-4).sin().abs(),
        2.0 + (k % 7) as f64 * 0.1,
    )
}

/// The same motion from free travel on (0 rad, 16.4 rad below the documented contact angle):
/// the adaptive mode places each apply's contact.
fn inputs_from_free_travel(k: u64) -> (f64, f64) {
    let (angle, current) = inputs(k);
    (2.6 * (angle - 16.0), current)
}

/// Median over 11 rounds of the time of one call of `f` [s], `calls` calls a round.
fn median_per_call(calls: u64, mut f: impl FnMut(u64)) -> f64 {
    let mut rounds: Vec<f64> = (0..11)
        .map(|round| {
            let start = Instant::now();
            for k in 0..calls {
                f(round * calls + k);
            }
            start.elapsed().as_secs_f64() / calls as f64
        })
        .collect();
    rounds.sort_by(f64::total_cmp);
    rounds[5]
}

/// The median of one native estimator update [s], the unit of the ratios printed.
fn native_update() -> f64 {
    let p = EstimatorParams::DOCUMENTED;
    let mut s = VirtualSensor::new(&p);
    median_per_call(200_000, |k| {
        let (a, i) = inputs(k);
        black_box(s.update(&p, black_box(a), black_box(i)).clamp_force);
    })
}

fn update(c: &mut Criterion) {
    let p = EstimatorParams::DOCUMENTED;
    let mut s = VirtualSensor::new(&p);
    let mut k = 0u64;
    println!(
        "estimator update (one sample): median {:.1} ns",
        1e9 * native_update()
    );
    c.bench_function("estimator update (one sample)", |b| {
        b.iter(|| {
            k += 1;
            let (a, i) = inputs(k);
            black_box(s.update(&p, black_box(a), black_box(i)).clamp_force)
        })
    });
}

fn update_adaptive(c: &mut Criterion) {
    let mut p = EstimatorParams::DOCUMENTED;
    p.adaptive.estimator_mode = 1;
    let mut s = VirtualSensor::new(&p);
    let method = native_update();
    let adaptive = median_per_call(200_000, |k| {
        let (a, i) = inputs_from_free_travel(k);
        black_box(s.update(&p, black_box(a), black_box(i)).clamp_force);
    });
    println!(
        "estimator update, adaptive mode (one sample, a fit every 50, applies from free travel): median {:.1} ns, {:.2} x the method's mode",
        1e9 * adaptive,
        adaptive / method
    );
    let mut k = 0u64;
    c.bench_function(
        "estimator update, adaptive mode from free travel (one sample)",
        |b| {
            b.iter(|| {
                k += 1;
                let (a, i) = inputs_from_free_travel(k);
                black_box(s.update(&p, black_box(a), black_box(i)).clamp_force)
            })
        },
    );
}

fn do_step(c: &mut Criterion) {
    let callbacks = CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    // A NULL logger is refused at instantiation; any non-NULL one will do as nothing is logged.
    extern "C" fn quiet(
        _: *mut std::ffi::c_void,
        _: *const std::ffi::c_char,
        _: u32,
        _: *const std::ffi::c_char,
        _: *const std::ffi::c_char,
    ) {
    }
    // SAFETY: the glue passes no variadic arguments, and on this ABI a call through the
    // variadic type with none is a call of the non-variadic function.
    let logger = Some(unsafe {
        std::mem::transmute::<
            extern "C" fn(
                *mut std::ffi::c_void,
                *const std::ffi::c_char,
                u32,
                *const std::ffi::c_char,
                *const std::ffi::c_char,
            ),
            unsafe extern "C" fn(
                *mut std::ffi::c_void,
                *const std::ffi::c_char,
                u32,
                *const std::ffi::c_char,
                *const std::ffi::c_char,
                ...
            ),
        >(quiet)
    });
    let callbacks = CallbackFunctions {
        logger,
        ..callbacks
    };
    let guid = std::ffi::CString::new(fmi2::table::guid::<EstimatorFmu>()).unwrap();
    let vrs = [
        estimator_fmu::vr::MOTOR_ANGLE,
        estimator_fmu::vr::MOTOR_CURRENT_Q,
    ];
    for mode in [0, 1] {
        // SAFETY: NUL-terminated strings and callbacks that outlive the instance; the instance is
        // only used while live (freed once, at the end) and every array holds the length given.
        unsafe {
            let c_ = api::instantiate::<EstimatorFmu>(
                c"bench".as_ptr(),
                CO_SIMULATION,
                guid.as_ptr(),
                std::ptr::null(),
                &callbacks,
                0,
                0,
            );
            api::setup_experiment::<EstimatorFmu>(c_, 0, 0.0, 0.0, 0, 0.0);
            api::enter_initialization_mode::<EstimatorFmu>(c_);
            let mode_vr = estimator_fmu::vr::ESTIMATOR_MODE;
            api::set_integer::<EstimatorFmu>(c_, &mode_vr, 1, &mode);
            api::exit_initialization_mode::<EstimatorFmu>(c_);
            // One communication point after the other, whichever closure steps: a step is fmi2OK
            // (0) only at the instance's own time.
            let steps = std::cell::Cell::new(0u64);
            let step = || {
                let k = steps.get();
                steps.set(k + 1);
                let status = api::do_step::<EstimatorFmu>(c_, k as f64 * 2e-4, 2e-4, 1);
                assert_eq!(status, 0, "fmi2DoStep at step {k}");
            };
            // The inputs advance with the calls that set them, so that the held-input steps in
            // between pause the motion instead of making it jump.
            let sets = std::cell::Cell::new(0u64);
            let set_and_step = || {
                let j = sets.get();
                sets.set(j + 1);
                let (a, i) = inputs(j);
                api::set_real::<EstimatorFmu>(c_, vrs.as_ptr(), 2, [a, i].as_ptr());
                step();
            };
            let native = native_update();
            let (with_inputs, alone) = (
                median_per_call(200_000, |_| set_and_step()),
                median_per_call(200_000, |_| step()),
            );
            println!(
                "estimator_mode {mode}: fmi2SetReal + fmi2DoStep: median {:.1} ns ({:.2} x one native update); fmi2DoStep alone: {:.1} ns ({:.2} x)",
                1e9 * with_inputs,
                with_inputs / native,
                1e9 * alone,
                alone / native
            );
            c.bench_function(
                &format!("fmi2SetReal + fmi2DoStep (0.2 ms, estimator_mode {mode})"),
                |b| b.iter(set_and_step),
            );
            c.bench_function(
                &format!("fmi2DoStep (0.2 ms, inputs held, estimator_mode {mode})"),
                |b| b.iter(step),
            );
            api::free_instance::<EstimatorFmu>(c_);
        }
    }
}

fn co_simulation(c: &mut Criterion) {
    let (plant, p) = (PlantParams::default(), EstimatorParams::DOCUMENTED);
    let run = || black_box(record(Profile::Stepwise, &plant, &p));
    let mut times: Vec<f64> = (0..5)
        .map(|_| {
            let start = Instant::now();
            run();
            start.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    println!(
        "32 s stepwise, native plant + estimator co-simulation: median {:.3} s ({:.4} x real time)",
        times[2],
        times[2] / Profile::Stepwise.duration()
    );
    let mut group = c.benchmark_group("co-simulation");
    group.sample_size(10);
    group.bench_function("32 s stepwise, plant + estimator, native", |b| b.iter(run));
    group.finish();
}

criterion_group!(benches, update, update_adaptive, do_step, co_simulation);
criterion_main!(benches);
