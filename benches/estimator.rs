//! Cost of one estimator update (Eq. 14, 8-10, 15-21 for one 0.2 ms sample) and of one
//! `fmi2DoStep` of 0.2 ms through the FMI glue; both against the 200 us sample budget.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use emb_force::estimator::VirtualSensor;
use estimator_fmu::EstimatorFmu;
use fmi2::api;
use fmi2::ffi::{CallbackFunctions, CO_SIMULATION};

fn inputs(k: u64) -> (f64, f64) {
    (
        16.0 + 10.0 * ((k % 5000) as f64 * 2e-4).sin().abs(),
        2.0 + (k % 7) as f64 * 0.1,
    )
}

fn update(c: &mut Criterion) {
    let p = emb_force::estimator::EstimatorParams::DOCUMENTED;
    let mut s = VirtualSensor::new(&p);
    let mut k = 0u64;
    c.bench_function("estimator update (one sample)", |b| {
        b.iter(|| {
            k += 1;
            let (a, i) = inputs(k);
            black_box(s.update(&p, black_box(a), black_box(i)).clamp_force)
        })
    });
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
        api::exit_initialization_mode::<EstimatorFmu>(c_);
        let mut k = 0u64;
        c.bench_function("fmi2SetReal + fmi2DoStep (0.2 ms)", |b| {
            b.iter(|| {
                let (a, i) = inputs(k);
                api::set_real::<EstimatorFmu>(c_, vrs.as_ptr(), 2, [a, i].as_ptr());
                let s = api::do_step::<EstimatorFmu>(c_, k as f64 * 2e-4, 2e-4, 1);
                k += 1;
                black_box(s)
            })
        });
        api::free_instance::<EstimatorFmu>(c_);
    }
}

criterion_group!(benches, update, do_step);
criterion_main!(benches);
