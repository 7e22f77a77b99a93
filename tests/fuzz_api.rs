//! Seeded property test of the FMI API of both FMUs: random call sequences with random
//! arguments, and random or mutated bytes fed to fmi2DeSerializeFMUstate. Invariants: every
//! status is one this FMU may give for the call (fmi2Warning only from fmi2DoStep, fmi2Discard
//! only from the status getters, fmi2Fatal and fmi2Pending never: no panic reaches the
//! boundary), and with default parameters no NaN reaches an output. The budget is fixed: 300 random
//! sequences on the estimator, 100 on the plant and 20,000 random blobs (well under a second in
//! release); `EMB_FUZZ_CASES=N` sets all three to N for a long run, and `--nocapture` prints
//! the counts. Beyond the API: 200 random parameter sets that pass validation (each parameter
//! at its default, an end of its bounds or drawn within them), on random inputs and steps,
//! never give a fused estimate that is not finite or beyond `force_limit`.

mod support;

use fmi2::api;
use fmi2::Model;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{Slave, DISCARD, ERROR, OK, WARNING};

/// What a call may return: the life-cycle, get/set and FMU-state calls succeed or fail.
const OK_OR_ERROR: &[u32] = &[OK, ERROR];
/// fmi2DoStep also warns (a rejected input sample).
const STEP: &[u32] = &[OK, WARNING, ERROR];
/// The status getters also discard (a status kind that does not exist here).
const STATUS_GETTER: &[u32] = &[OK, DISCARD, ERROR];

fn cases(default: usize) -> usize {
    std::env::var("EMB_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

fn value(rng: &mut ChaCha8Rng) -> f64 {
    match rng.random_range(0..8) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300 * if rng.random() { 1.0 } else { -1.0 },
        4 => 0.0,
        _ => rng.random_range(-50.0..50.0),
    }
}

/// The calls, weighted so that sequences get far: 0 setup, 1 enter, 2 exit, 3 doStep, 6 set
/// an input, 8 set a parameter, 9 get outputs, 10 terminate, 11 reset, 12 get state, 13 set
/// state, 14 deserialize, 15 getInteger, 16 a status getter, 17 get/set Boolean, 18 cancel step.
const OPS: [u8; 37] = [
    0, 1, 2, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 3, 6, 6, 6, 6, 6, 8, 9, 9, 9, 10, 11, 11, 11, 12, 13,
    14, 15, 15, 16, 16, 17, 18,
];

/// One random sequence of calls on one instance, mostly started with a legal initialization;
/// returns the number of calls and of steps that succeeded.
fn sequence<M: Model>(
    rng: &mut ChaCha8Rng,
    inputs: &[u32],
    outputs: &[u32],
    parameters: &[u32],
) -> (usize, usize) {
    let s = Slave::<M>::instantiate("fuzz").expect("instantiate");
    if rng.random_range(0..4) > 0 {
        assert_eq!((s.setup(0.0), s.enter_init(), s.exit_init()), (OK, OK, OK));
    }
    let mut steps = 0;
    let mut time = 0.0;
    let mut states: Vec<*mut std::ffi::c_void> = Vec::new();
    let mut blob: Vec<u8> = Vec::new();
    let mut touched_parameters = false;
    let calls = rng.random_range(1..200);
    for _ in 0..calls {
        let op = OPS[rng.random_range(0..OPS.len())];
        let mut allowed = OK_OR_ERROR;
        let status = match op {
            0 => s.setup(0.0),
            1 => s.enter_init(),
            2 => s.exit_init(),
            3 => {
                let h = match rng.random_range(0..20) {
                    0 => -1e-4,
                    1 => 0.0,
                    2 => f64::NAN,
                    3..=5 => rng.random_range(1e-5..2e-3),
                    _ => 2e-4,
                };
                let t = if rng.random_range(0..30) == 0 {
                    time + 1.0
                } else {
                    time
                };
                allowed = STEP;
                let st = s.do_step(t, h);
                if st <= WARNING {
                    time = t + h;
                    steps += 1;
                }
                st
            }
            6 => {
                let vr = inputs[rng.random_range(0..inputs.len())];
                s.set_real(&[vr], &[value(rng)])
            }
            8 => {
                let vr = if rng.random() {
                    parameters[rng.random_range(0..parameters.len())]
                } else {
                    rng.random_range(0..400)
                };
                touched_parameters = true;
                s.set_real(&[vr], &[value(rng)])
            }
            9 => {
                let (st, v) = s.get_real(outputs);
                if st == OK && !touched_parameters {
                    assert!(v.iter().all(|x| x.is_finite()), "non-finite output {v:?}");
                }
                st
            }
            10 => s.terminate(),
            11 => {
                let st = s.reset();
                if st == OK {
                    time = 0.0;
                    touched_parameters = false;
                    if rng.random_range(0..5) > 0 {
                        assert_eq!((s.setup(0.0), s.enter_init(), s.exit_init()), (OK, OK, OK));
                    }
                }
                st
            }
            12 => {
                let mut state = std::ptr::null_mut();
                let st = s.get_state(&mut state);
                if st == OK {
                    blob = s.serialize(state).1;
                    states.push(state);
                }
                st
            }
            13 => match states.last() {
                // A restored state carries its own time; the master must continue from it.
                Some(&state) => {
                    time = f64::NAN;
                    s.set_state(state)
                }
                None => OK,
            },
            14 => {
                let mut bad = blob.clone();
                match rng.random_range(0..4) {
                    0 if !bad.is_empty() => {
                        let i = rng.random_range(0..bad.len());
                        bad[i] ^= 1 << rng.random_range(0..8);
                    }
                    1 => bad.truncate(rng.random_range(0..=bad.len())),
                    2 => {
                        bad = (0..rng.random_range(0..300))
                            .map(|_| rng.random())
                            .collect()
                    }
                    _ => {}
                }
                let mut state = std::ptr::null_mut();
                let st = s.deserialize(&bad, &mut state);
                if st == OK {
                    assert_eq!(bad, blob, "only an intact blob deserializes");
                    states.push(state);
                } else {
                    assert!(state.is_null());
                }
                st
            }
            15 => s.get_integer(&[rng.random_range(0..200u32)]).0,
            16 => {
                allowed = STATUS_GETTER;
                status_getter::<M>(&s, rng.random_range(0..5), rng.random_range(0..6))
            }
            17 => {
                let vr = rng.random_range(0..200u32);
                if rng.random() {
                    s.get_boolean(&[vr]).0
                } else {
                    s.set_boolean(&[vr], &[rng.random_range(-1..3)])
                }
            }
            // Legal in no state (doStep never returns fmi2Pending): always refused.
            _ => {
                allowed = &[ERROR];
                s.cancel_step()
            }
        };
        assert!(
            allowed.contains(&status),
            "call {op}: status {status} is not one of {allowed:?}"
        );
        if time.is_nan() {
            // After fmi2SetFMUstate the time is the saved one: ask the FMU.
            let mut t = 0.0;
            // SAFETY: a live instance and a writable Real.
            let st = unsafe { api::get_real_status::<M>(s.c, 2, &mut t) };
            time = if st == OK { t } else { 0.0 };
        }
    }
    for mut state in states {
        assert_eq!(s.free_state(&mut state), OK);
    }
    (calls, steps)
}

/// One of the five fmi2Get*Status functions with status kind `kind`; only the last successful
/// time (Real, kind 2) and terminated (Boolean, kind 3) exist, the others discard.
fn status_getter<M: Model>(s: &Slave<M>, which: u32, kind: u32) -> u32 {
    let (mut status, mut real, mut integer, mut boolean) = (0, 0.0, 0, 0);
    let mut string = std::ptr::null();
    // SAFETY: a live instance and a writable value of the getter's type.
    let got = unsafe {
        match which {
            0 => api::get_status::<M>(s.c, kind, &mut status),
            1 => api::get_real_status::<M>(s.c, kind, &mut real),
            2 => api::get_integer_status::<M>(s.c, kind, &mut integer),
            3 => api::get_boolean_status::<M>(s.c, kind, &mut boolean),
            _ => api::get_string_status::<M>(s.c, kind, &mut string),
        }
    };
    let exists = matches!((which, kind), (1, 2) | (3, 3));
    if got != ERROR {
        assert_eq!(got == OK, exists, "getter {which}, kind {kind}: {got}");
    }
    got
}

/// `n` sequences; returns the calls made and the steps that succeeded.
fn run<M: Model>(
    seed: u64,
    n: usize,
    inputs: &[u32],
    outputs: &[u32],
    parameters: &[u32],
) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| sequence::<M>(&mut rng, inputs, outputs, parameters))
        .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1))
}

#[test]
fn random_call_sequences_never_crash_the_estimator() {
    let n = cases(300);
    use estimator_fmu::vr::*;
    let (calls, steps) = run::<estimator_fmu::EstimatorFmu>(
        1,
        n,
        &[MOTOR_ANGLE, MOTOR_CURRENT_Q],
        &estimator_fmu::REAL_OUTPUTS,
        &[
            STIFFNESS_A3,
            STIFFNESS_A0,
            DIFFERENTIATOR_BANDWIDTH,
            PROCESS_NOISE,
            MEASUREMENT_NOISE,
            SAMPLE_PERIOD,
            FORCE_LIMIT,
        ],
    );
    println!("estimator: {n} sequences, {calls} calls, {steps} steps, no crash");
    assert!(
        calls > 20_000 && steps > 1_000,
        "{calls} calls, {steps} steps"
    );
}

#[test]
fn random_call_sequences_never_crash_the_plant() {
    let n = cases(100);
    use plant_fmu::vr::*;
    let (calls, steps) = run::<plant_fmu::PlantFmu>(
        2,
        n,
        &[FORCE_DEMAND, FORCE_FEEDBACK],
        &plant_fmu::OUTPUTS.map(|(_, vr)| vr),
        &[DT, KM, GAMMA, K1, CURRENT_NOISE_STD],
    );
    println!("plant: {n} sequences, {calls} calls, {steps} steps, no crash");
    assert!(calls > 7_000 && steps > 300, "{calls} calls, {steps} steps");
}

#[test]
fn random_bytes_never_deserialize() {
    let s = Slave::<estimator_fmu::EstimatorFmu>::ready("bytes");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = cases(20_000);
    for _ in 0..n {
        let len = rng.random_range(0..600);
        let mut bytes = vec![0u8; len];
        rng.fill(bytes.as_mut_slice());
        if rng.random() && bytes.len() >= 4 {
            bytes[..4].copy_from_slice(b"FMI2");
        }
        let mut state = std::ptr::null_mut();
        assert_eq!(s.deserialize(&bytes, &mut state), ERROR);
        assert!(state.is_null());
    }
    println!("deserialize: {n} random blobs, all refused");
}

/// A value inside `bounds`: uniform over the range, or log-uniform over the decades of a
/// positive range, with its ends drawn now and then.
fn within(rng: &mut ChaCha8Rng, (min, max): emb_force::estimator::bounds::Bounds) -> f64 {
    let (lo, hi) = (min.unwrap_or(-1e6), max.unwrap_or(1e6));
    match rng.random_range(0..10) {
        0 => lo,
        1 => hi,
        2..=5 if lo > 0.0 => (rng.random_range(lo.ln()..=hi.ln())).exp().clamp(lo, hi),
        _ => rng.random_range(lo..=hi),
    }
}

#[test]
fn random_valid_parameter_sets_never_give_an_implausible_fused_estimate() {
    use emb_force::estimator::{EstimatorParams, VirtualSensor};
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (mut sets, mut steps) = (0, 0);
    while sets < cases(200) {
        // Each parameter drawn within its bounds or left at its default, set through the FMU's
        // own setter of that name.
        let mut fmu = estimator_fmu::EstimatorFmu::default();
        let d = EstimatorParams::DOCUMENTED;
        for (name, default, bounds) in d.table() {
            let value = if rng.random_bool(0.5) {
                within(&mut rng, bounds)
            } else {
                default
            };
            let variable = estimator_fmu::EstimatorFmu::VARIABLES
                .iter()
                .find(|v| v.name == name)
                .expect("every parameter is a variable");
            let fmi2::Kind::Real { set: Some(set), .. } = variable.kind else {
                panic!("{name} is a settable Real");
            };
            set(&mut fmu, value);
        }
        let mut p = *fmu.params();
        p.adaptive.estimator_mode = rng.random_range(0..=1);
        if p.validate().is_err() {
            continue;
        }
        sets += 1;
        let mut sensor = VirtualSensor::new(&p);
        let contact = p.stiffness.contact_angle;
        for _ in 0..400 {
            let h = 10f64.powf(rng.random_range(-4.7..-2.3));
            let angle =
                (contact + rng.random_range(-5.0..200.0)).clamp(-p.angle_limit, p.angle_limit);
            let current = rng.random_range(-1.0..1.0) * p.current_limit;
            let e = sensor.step(&p, &p.at_step(h), angle, current);
            assert!(
                e.clamp_force.is_finite() && e.clamp_force.abs() <= p.force_limit,
                "{p:?}: clamp_force {} at h = {h}",
                e.clamp_force
            );
            assert!(e.covariance.is_finite() && e.covariance >= 0.0, "{p:?}");
            steps += 1;
        }
    }
    println!("{sets} valid parameter sets, {steps} steps, every fused estimate plausible");
}
