//! Real-time discipline: `fmi2DoStep` and the per-step get/set calls of both FMUs allocate
//! nothing, also on the rejected-input path that logs. Counted by a global allocator that
//! counts the allocations of the measuring thread only.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, c_void};

use estimator_fmu::EstimatorFmu;
use plant_fmu::PlantFmu;
use fmi2::api;
use fmi2::ffi::{CStatus, CallbackFunctions, CallbackLogger, CO_SIMULATION};
use fmi2::{table, Model};

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

fn allocations_during(f: impl FnOnce()) -> u64 {
    COUNT.with(|c| c.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    COUNT.with(Cell::get)
}

extern "C" fn silent(
    _: *mut c_void,
    _: *const c_char,
    _: CStatus,
    _: *const c_char,
    _: *const c_char,
) {
}

fn logger() -> CallbackLogger {
    // SAFETY: the FMU passes no variadic arguments; on this ABI the calls are the same.
    Some(unsafe {
        std::mem::transmute::<
            extern "C" fn(*mut c_void, *const c_char, CStatus, *const c_char, *const c_char),
            unsafe extern "C" fn(
                *mut c_void,
                *const c_char,
                CStatus,
                *const c_char,
                *const c_char,
                ...
            ),
        >(silent)
    })
}

/// Runs `steps` communication steps of 0.2 ms, setting `inputs` (a NaN every 50th step)
/// and reading `outputs` each step; returns the allocations counted and the worst status.
fn count_steps<M: Model>(
    inputs: [u32; 2],
    outputs: &[u32],
    value: impl Fn(usize) -> [f64; 2],
    steps: usize,
) -> (u64, CStatus) {
    let callbacks = CallbackFunctions {
        logger: logger(),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let guid = std::ffi::CString::new(table::guid::<M>()).unwrap();
    let mut out = vec![0.0; outputs.len()];
    let mut worst = 0;
    unsafe {
        let c = api::instantiate::<M>(
            c"rt".as_ptr(),
            CO_SIMULATION,
            guid.as_ptr(),
            std::ptr::null(),
            &callbacks,
            0,
            0,
        );
        assert!(!c.is_null());
        assert_eq!(api::setup_experiment::<M>(c, 0, 0.0, 0.0, 0, 0.0), 0);
        assert_eq!(api::enter_initialization_mode::<M>(c), 0);
        assert_eq!(api::exit_initialization_mode::<M>(c), 0);
        let n = allocations_during(|| {
            for k in 0..steps {
                let mut v = value(k);
                if k % 50 == 49 {
                    v[0] = f64::NAN;
                }
                worst = worst.max(api::set_real::<M>(c, inputs.as_ptr(), 2, v.as_ptr()));
                worst = worst.max(api::do_step::<M>(c, k as f64 * 2e-4, 2e-4, 1));
                worst = worst.max(api::get_real::<M>(
                    c,
                    outputs.as_ptr(),
                    outputs.len(),
                    out.as_mut_ptr(),
                ));
            }
        });
        api::free_instance::<M>(c);
        (n, worst)
    }
}

#[test]
fn do_step_and_per_step_get_set_never_allocate() {
    let probe = allocations_during(|| drop(std::hint::black_box(Vec::<u8>::with_capacity(8))));
    assert_eq!(probe, 1, "the counter sees allocations");
    let (n, worst) = count_steps::<EstimatorFmu>(
        [0, 1],
        &[10, 11, 12, 13, 14, 15],
        |k| [16.0 + k as f64 * 1e-3, 3.0],
        5_000,
    );
    assert_eq!(worst, 1, "NaN samples give fmi2Warning, nothing worse");
    assert_eq!(n, 0, "estimator allocated {n} times in 5,000 steps");

    let (n, worst) = count_steps::<PlantFmu>(
        [0, 1],
        &[10, 11, 12, 13, 14],
        |k| [if k > 100 { 5000.0 } else { 0.0 }, 0.0],
        5_000,
    );
    assert_eq!(worst, 1);
    assert_eq!(n, 0, "plant allocated {n} times in 5,000 steps");
}
