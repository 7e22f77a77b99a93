//! Real-time discipline: `fmi2DoStep` and the per-step get/set calls of both FMUs, and the
//! Boolean get/set of the glue, allocate nothing, also on the rejected-input and refused-call
//! paths that log. Counted by a global allocator that counts the allocations of the measuring
//! thread only.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, c_void};

use estimator_fmu::EstimatorFmu;
use fmi2::api;
use fmi2::ffi::{CStatus, CallbackFunctions, CallbackLogger, Component, CO_SIMULATION};
use fmi2::{table, InitError, Logger, Model, ModelInfo, Status, Variable};
use plant_fmu::PlantFmu;
use serde::{Deserialize, Serialize};

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every request goes unchanged to the system allocator, which upholds the
// `GlobalAlloc` contract; counting touches only const-initialized thread-locals, which do not
// allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            COUNT.with(|c| c.set(c.get() + 1));
        }
        // SAFETY: the caller's layout, which `GlobalAlloc::alloc` requires to be non-zero-sized.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` (via `alloc` above) with this `layout`.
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
    // SAFETY: the glue passes no variadic arguments, and on this ABI a call through the
    // variadic type with none is a call of the non-variadic function.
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

/// An initialized instance of `M` with a silent logger; `f` runs on it, then it is freed.
fn with_instance<M: Model, R>(f: impl FnOnce(Component) -> R) -> R {
    let callbacks = CallbackFunctions {
        logger: logger(),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let guid = std::ffi::CString::new(table::guid::<M>()).unwrap();
    // SAFETY: NUL-terminated strings and callbacks that outlive the instance, which is freed
    // once, at the end, and passed to `f` only while live.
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
        let result = f(c);
        api::free_instance::<M>(c);
        result
    }
}

/// Runs `steps` communication steps of `step(k)`, setting `inputs` (a NaN every 50th step)
/// and reading `outputs` each step; returns the allocations counted and the worst status.
fn count_steps<M: Model>(
    inputs: [u32; 2],
    outputs: &[u32],
    value: impl Fn(usize) -> [f64; 2],
    step: impl Fn(usize) -> f64,
    steps: usize,
) -> (u64, CStatus) {
    let mut out = vec![0.0; outputs.len()];
    let mut worst = 0;
    let mut t = 0.0;
    with_instance::<M, _>(|c| {
        let n = allocations_during(|| {
            for k in 0..steps {
                let mut v = value(k);
                if k % 50 == 49 {
                    v[0] = f64::NAN;
                }
                // SAFETY: a live instance; the arrays hold the lengths given.
                unsafe {
                    worst = worst.max(api::set_real::<M>(c, inputs.as_ptr(), 2, v.as_ptr()));
                    worst = worst.max(api::do_step::<M>(c, t, step(k), 1));
                    worst = worst.max(api::get_real::<M>(
                        c,
                        outputs.as_ptr(),
                        outputs.len(),
                        out.as_mut_ptr(),
                    ));
                }
                t += step(k);
            }
        });
        (n, worst)
    })
}

/// A model with Boolean variables, for the glue's Boolean get/set.
#[derive(Clone, Default, Serialize, Deserialize)]
struct Switch {
    on: bool,
    invert: bool,
    was_on: bool,
}

impl Model for Switch {
    const INFO: ModelInfo = ModelInfo {
        model_name: "Switch",
        model_identifier: "Switch",
        description: "",
        version: "1",
        state_version: 1,
        default_experiment: fmi2::DefaultExperiment {
            start_time: 0.0,
            stop_time: 1.0,
            step_size: 2e-4,
        },
    };
    const VARIABLES: &'static [Variable<Self>] = &[
        fmi2::boolean_input! { vr: 0, name: "on", description: "", field: on },
        fmi2::boolean_output! { vr: 10, name: "was_on", description: "", get: |m| m.was_on },
        fmi2::boolean_parameter! {
            vr: 100, name: "invert", variability: Tunable, description: "", field: invert,
        },
    ];
    fn initialize(&mut self, _: f64) -> Result<(), InitError> {
        Ok(())
    }
    fn do_step(&mut self, _: f64, _: f64, _: &Logger) -> Status {
        self.was_on = self.on != self.invert;
        Status::Ok
    }
}

#[test]
fn boolean_get_and_set_never_allocate() {
    let (n, worst, refused) = with_instance::<Switch, _>(|c| {
        let (vrs, mut out, mut worst, mut refused) = ([0u32, 100], [0; 3], 0, 0);
        let n = allocations_during(|| {
            for k in 0..2_000 {
                let values = [k % 3, k % 2];
                let (on, invert) = (values[0] != 0, values[1] != 0);
                // SAFETY: a live instance; the arrays hold the lengths given.
                unsafe {
                    worst = worst.max(api::set_boolean::<Switch>(
                        c,
                        vrs.as_ptr(),
                        2,
                        values.as_ptr(),
                    ));
                    worst = worst.max(api::do_step::<Switch>(c, k as f64 * 2e-4, 2e-4, 1));
                    worst = worst.max(api::get_boolean::<Switch>(
                        c,
                        [0, 10, 100].as_ptr(),
                        3,
                        out.as_mut_ptr(),
                    ));
                }
                assert_eq!(out, [on, on != invert, invert].map(i32::from));
            }
            // A refused call (an output) logs and changes nothing, still without allocating.
            // SAFETY: as above.
            refused =
                unsafe { api::set_boolean::<Switch>(c, [0, 10].as_ptr(), 2, [0, 0].as_ptr()) };
        });
        (n, worst, refused)
    });
    assert_eq!(
        (worst, refused),
        (0, 3),
        "Booleans set and read, the output refused"
    );
    assert_eq!(n, 0, "Boolean get/set allocated {n} times");
}

#[test]
fn do_step_and_per_step_get_set_never_allocate() {
    let probe = allocations_during(|| drop(std::hint::black_box(Vec::<u8>::with_capacity(8))));
    assert_eq!(probe, 1, "the counter sees allocations");
    use estimator_fmu::vr::{MOTOR_ANGLE, MOTOR_CURRENT_Q};
    let (n, worst) = count_steps::<EstimatorFmu>(
        [MOTOR_ANGLE, MOTOR_CURRENT_Q],
        &estimator_fmu::REAL_OUTPUTS,
        |k| [16.0 + k as f64 * 1e-3, 3.0],
        |_| 2e-4,
        5_000,
    );
    assert_eq!(worst, 1, "NaN samples give fmi2Warning, nothing worse");
    assert_eq!(n, 0, "estimator allocated {n} times in 5,000 steps");
    // Variable steps: each new step size is discretised anew, inside fmi2DoStep.
    let (n, worst) = count_steps::<EstimatorFmu>(
        [MOTOR_ANGLE, MOTOR_CURRENT_Q],
        &estimator_fmu::REAL_OUTPUTS,
        |k| [16.0 + k as f64 * 1e-3, 3.0],
        |k| [2e-4, 1e-3, 5e-5, 2e-3, 3.3e-4][k % 5],
        5_000,
    );
    assert_eq!(worst, 1);
    assert_eq!(
        n, 0,
        "estimator allocated {n} times in 5,000 variable steps"
    );

    use plant_fmu::vr::{FORCE_DEMAND, FORCE_FEEDBACK};
    let (n, worst) = count_steps::<PlantFmu>(
        [FORCE_DEMAND, FORCE_FEEDBACK],
        &plant_fmu::OUTPUTS.map(|(_, vr)| vr),
        |k| [if k > 100 { 5000.0 } else { 0.0 }, 0.0],
        |_| 2e-4,
        5_000,
    );
    assert_eq!(worst, 1);
    assert_eq!(n, 0, "plant allocated {n} times in 5,000 steps");
}

#[test]
fn the_adaptive_step_never_allocates() {
    use emb_force::estimator::{EstimatorParams, VirtualSensor};
    let mut p = EstimatorParams::DOCUMENTED;
    p.adaptive.estimator_mode = 1;
    p.torque_balance.standstill_speed = 5.0;
    let mut sensor = VirtualSensor::new(&p);
    let d = p.at_step(p.sample_period);
    let contact = p.stiffness.contact_angle;
    // Triangles over the curve from free travel on, 0.4 s each: each apply places its contact,
    // the adaptation sees both directions and fits.
    let n = allocations_during(|| {
        for k in 0..20_000 {
            let phase = (k % 2_000) as f64 / 1_000.0;
            let angle = contact - 8.0 + 20.0 * if phase < 1.0 { phase } else { 2.0 - phase };
            let current = 0.5 + 0.3 * (angle - contact).max(0.0);
            std::hint::black_box(sensor.step(&p, &d, angle, current));
        }
    });
    assert_eq!(
        n, 0,
        "the adaptive mode allocated {n} times in 20,000 steps"
    );
    assert_ne!(sensor.curve_estimate(&p), (contact, 1.0), "no fit ran");
}
