//! The estimator FMU through the FMI 2.0 API: call sequences, bad input, FMU states, equality
//! with the library's offline results, and its parameters read from the resources at
//! instantiation. Without a resource location it starts from the documented defaults.

mod support;

use emb_force::estimator::{EstimatorParams, VirtualSensor};
use estimator_fmu::vr::{
    ANGLE_LIMIT, CLAMP_FORCE, CONTACT_ANGLE as CONTACT, ESTIMATOR_STATUS as STATUS,
    FAULT_DETECTION, FRICTION_LOAD_COEFFICIENT as FRICTION_LOAD, GEAR_GAIN, MOTOR_ANGLE as ANGLE,
    MOTOR_CURRENT_Q as CURRENT, PROCESS_NOISE as Q, SAMPLE_PERIOD as PERIOD, STIFFNESS_A0 as A0,
    STIFFNESS_A1 as A1, STIFFNESS_A3 as A3,
};
use estimator_fmu::{EstimatorFmu, REAL_OUTPUTS as OUTPUTS};
use support::{Slave, ERROR, OK, WARNING};

type Fmu = Slave<EstimatorFmu>;

const TS: f64 = 2e-4;

/// A synthetic encoder/current series: a slow apply/release past the contact point.
fn input(k: usize) -> (f64, f64) {
    let t = k as f64 * TS;
    let angle = 16.0 + 12.0 * (1.0 - (t * 3.0).cos());
    let angle =
        (angle / (std::f64::consts::TAU / 1000.0)).floor() * (std::f64::consts::TAU / 1000.0);
    (
        angle,
        2.0 + 6.0 * (t * 3.0).sin().abs() + 0.05 * ((k * 7919) % 13) as f64,
    )
}

fn step(f: &Fmu, k: usize, (angle, current): (f64, f64)) -> (u32, Vec<f64>) {
    assert_eq!(f.set_real(&[ANGLE, CURRENT], &[angle, current]), OK);
    let s = f.do_step(k as f64 * TS, TS);
    let (g, out) = f.get_real(&OUTPUTS);
    assert_eq!(g, OK);
    (s, out)
}

#[test]
fn outputs_equal_the_offline_library_bit_for_bit() {
    let f = Fmu::ready("bit-exact");
    let p = EstimatorParams::DOCUMENTED;
    let mut sensor = VirtualSensor::new(&p);
    for k in 0..5000 {
        let (a, i) = input(k);
        let (s, out) = step(&f, k, (a, i));
        assert_eq!(s, OK);
        let e = *sensor.update(&p, a, i);
        let expected = e.reals();
        assert_eq!(
            out.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            expected.map(f64::to_bits),
            "sample {k}"
        );
    }
}

/// The Real outputs as bits and the status.
fn outputs(f: &Fmu) -> (Vec<u64>, i32) {
    let (s, reals) = f.get_real(&OUTPUTS);
    assert_eq!(s, OK);
    let (s, status) = f.get_integer(&[STATUS]);
    assert_eq!(s, OK);
    (reals.into_iter().map(f64::to_bits).collect(), status[0])
}

#[test]
fn one_update_per_step_discretised_for_the_step_taken() {
    // Variable steps from 0.05 to 2 ms: each fmi2DoStep is one library update (with the fault
    // detector, on by default) on the inputs of its communication point, discretised for the
    // time since the previous one (the previous step), bit for bit.
    let p = EstimatorParams {
        stiffness: emb_force::stiffness::StiffnessParams {
            a0: 0.9,
            ..EstimatorParams::DOCUMENTED.stiffness
        },
        ..EstimatorParams::DOCUMENTED
    };
    let f = Fmu::instantiate("variable").unwrap();
    assert_eq!((f.setup(0.0), f.enter_init()), (OK, OK));
    assert_eq!(f.set_real(&[A0], &[p.stiffness.a0]), OK);
    assert_eq!(f.exit_init(), OK);
    let mut sensor = VirtualSensor::new(&p);
    let mut detector = emb_force::fault::FaultDetector::default();
    let (mut t, mut previous) = (0.0, None);
    for (k, h) in [0.25, 1.0, 5.0, 10.0, 0.5, 2.5, 1.0]
        .into_iter()
        .cycle()
        .take(1400)
        .enumerate()
    {
        let h = h * TS;
        let x = input(k);
        let (s, out) = {
            assert_eq!(f.set_real(&[ANGLE, CURRENT], &[x.0, x.1]), OK);
            let s = f.do_step(t, h);
            (s, f.get_real(&OUTPUTS).1)
        };
        assert_eq!(s, OK);
        let interval = previous.unwrap_or(h);
        let e = detector
            .step(&mut sensor, &p, &p.at_step(interval), x.0, x.1)
            .reals();
        previous = Some(h);
        assert_eq!(
            out.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            e.map(f64::to_bits),
            "step {k} of {h} s"
        );
        t += h;
    }
}

#[test]
fn an_accumulating_clock_gives_the_outputs_of_the_exact_one_bit_for_bit() {
    // One hour at 1 ms and at 0.2 ms: `t += h` drifts from `k*h` by rounding, the
    // outputs must not (the update depends on the step, never on the time).
    for (h, steps) in [(1e-3, 3_600_000usize), (2e-4, 18_000_000)] {
        let exact = Fmu::ready("exact");
        let accumulated = Fmu::ready("accumulated");
        let mut t = 0.0;
        let mut drift = 0.0f64;
        for k in 0..steps {
            let x = input(k);
            for (f, time) in [(&exact, k as f64 * h), (&accumulated, t)] {
                assert_eq!(f.set_real(&[ANGLE, CURRENT], &[x.0, x.1]), OK);
                assert_eq!(
                    f.do_step(time, h),
                    OK,
                    "{h} s, step {k}: {}",
                    f.last_message()
                );
            }
            if k % 1000 == 999 || k + 1 == steps {
                assert_eq!(outputs(&exact), outputs(&accumulated), "{h} s, step {k}");
            }
            drift = drift.max((t - k as f64 * h).abs());
            t += h;
        }
        assert!(drift > 1e-10, "the clocks did drift apart: {drift} s");
    }
}

#[test]
fn illegal_calls_give_error_and_a_log_line_naming_the_call() {
    let f = Fmu::instantiate("illegal").unwrap();
    assert_eq!(f.do_step(0.0, TS), ERROR);
    assert!(
        f.last_message()
            .contains("fmi2DoStep: illegal call sequence"),
        "{}",
        f.last_message()
    );
    assert_eq!(f.reset(), OK);
    assert_eq!(f.exit_init(), ERROR);
    assert!(f.last_message().contains("fmi2ExitInitializationMode"));
    assert_eq!(f.reset(), OK);
    assert_eq!(f.setup(0.0), OK);
    assert_eq!(f.enter_init(), OK);
    assert_eq!(f.enter_init(), ERROR);
    assert!(f.last_message().contains("fmi2EnterInitializationMode"));
    // In the error state only a restricted set of calls is legal: doStep is not, reset is.
    assert_eq!(f.do_step(0.0, TS), ERROR);
    assert_eq!(f.reset(), OK);
    assert_eq!(f.terminate(), ERROR);
}

#[test]
fn bad_arguments_give_error_naming_the_call() {
    type Call = fn(&Fmu) -> u32;
    let cases: [(&str, Call); 6] = [
        ("value reference 999", |f| f.set_real(&[999], &[1.0])),
        ("is an output", |f| f.set_real(&[CLAMP_FORCE], &[1.0])),
        ("fixed parameter", |f| f.set_real(&[A3], &[1.0])),
        ("step size must be > 0", |f| f.do_step(0.0, 0.0)),
        ("step size must be > 0", |f| f.do_step(0.0, -TS)),
        ("does not match", |f| f.do_step(1.0, TS)),
    ];
    for (needle, call) in cases {
        let f = Fmu::ready("bad");
        assert_eq!(call(&f), ERROR, "{needle}");
        assert!(
            f.last_message().contains(needle),
            "{needle}: {}",
            f.last_message()
        );
        assert_eq!(f.log.last().unwrap().1, "logStatusError");
    }
    // A refused value is not applied, nor any other of the same call; a tunable parameter may
    // change between steps.
    let f = Fmu::ready("refused");
    let bits = |v: Vec<f64>| v.into_iter().map(f64::to_bits).collect::<Vec<_>>();
    let (s, before) = f.get_real(&[ANGLE, Q]);
    assert_eq!(s, OK);
    assert_eq!(f.set_real(&[ANGLE, Q], &[1.25, -1.0]), ERROR);
    let (s, after) = f.get_real(&[ANGLE, Q]);
    assert_eq!(s, OK, "fmi2GetReal is legal in the error state");
    assert_eq!(
        bits(after),
        bits(before),
        "nothing of a refused call applied"
    );
    assert_eq!(f.reset(), OK);
    let f = Fmu::ready("tunable");
    assert_eq!(f.set_real(&[Q], &[0.5]), OK);
    assert_eq!(f.get_real(&[Q]), (OK, vec![0.5]));
}

#[test]
fn nan_and_inf_inputs_skip_the_sample_and_the_next_good_one_bridges_their_time() {
    let clean = Fmu::ready("clean");
    let dirty = Fmu::ready("dirty");
    let (mut t_clean, mut t_dirty) = (0.0, 0);
    for k in 0..2000 {
        let x = input(k);
        // The clean FMU takes the good sample after the dirty one's gap as one long step.
        let long = if (k + 1) % 100 == 50 { 5.0 * TS } else { TS };
        assert_eq!(clean.set_real(&[ANGLE, CURRENT], &[x.0, x.1]), OK);
        let s = clean.do_step(t_clean, long);
        t_clean += long;
        let a = (s, clean.get_real(&OUTPUTS).1);
        if k % 100 == 50 {
            for bad in [
                (f64::NAN, x.1),
                (x.0, f64::INFINITY),
                (f64::NEG_INFINITY, f64::NAN),
                (1e300, x.1),
            ] {
                let before = dirty.get_real(&OUTPUTS);
                let (s, out) = step(&dirty, t_dirty, bad);
                t_dirty += 1;
                assert_eq!(s, WARNING);
                assert_eq!((OK, out), before, "outputs held over a rejected sample");
                let status = dirty.get_integer(&[STATUS]).1[0];
                assert!(status == 1 || status == 2, "{status}");
                assert!(dirty.last_message().contains("sample skipped"));
            }
        }
        let b = step(&dirty, t_dirty, x);
        t_dirty += 1;
        assert_eq!(a, b, "sample {k}");
        assert_eq!(dirty.get_integer(&[STATUS]), (OK, vec![0]));
    }
}

#[test]
fn a_flickering_input_is_one_episode_logged_once_per_status() {
    // A NaN current every 2nd sample, then NaN and 1e300 in turn, 0.8 s each: a warning per
    // status, not per sample (before: 2,000 and 4,001 lines), and one line once the input
    // has stayed good for 0.05 s.
    let f = Fmu::ready("flicker");
    let mut k = 0;
    for bad in [[f64::NAN; 2], [f64::NAN, 1e300]] {
        let before = f.log.len();
        for j in 0..4000 {
            let (angle, current) = input(k);
            let current = if j % 2 == 0 { bad[j / 2 % 2] } else { current };
            let (s, out) = step(&f, k, (angle, current));
            assert_eq!(s, if j % 2 == 0 { WARNING } else { OK }, "step {k}");
            assert!(out[0].is_finite(), "step {k}");
            k += 1;
        }
        let lines: Vec<_> = f.log[before..].iter().map(|l| l.2.clone()).collect();
        assert_eq!(
            lines.len(),
            usize::from(bad[1].is_finite()) + 1,
            "{lines:?}"
        );
        assert!(
            lines.iter().all(|m| m.contains("logged once per episode")),
            "{lines:?}"
        );
        let before = f.log.len();
        for _ in 0..300 {
            assert_eq!(step(&f, k, input(k)).0, OK);
            k += 1;
        }
        let lines: Vec<_> = f.log[before..].iter().map(|l| l.2.clone()).collect();
        assert_eq!(lines.len(), 1, "{lines:?}");
        assert!(
            lines[0].contains(&format!(
                "has been 0 for 0.05 s, after {} unusual steps",
                2000
            )),
            "{lines:?}"
        );
    }
}

#[test]
fn a_run_ending_in_an_episode_logs_its_end_once() {
    // 7 NaN samples, then fmi2Terminate within 0.05 s: its end line there (before: none),
    // not again at fmi2Reset; after a reset, a run cut off by fmi2Reset gets it there.
    let f = Fmu::ready("ends");
    let ends = |f: &Fmu| -> Vec<String> {
        f.log
            .iter()
            .map(|l| l.2.clone())
            .filter(|m| m.contains("the run ends"))
            .collect()
    };
    for k in 0..17 {
        let (angle, current) = input(k);
        let current = if k >= 10 { f64::NAN } else { current };
        step(&f, k, (angle, current));
    }
    assert_eq!(f.terminate(), OK);
    assert_eq!(
        ends(&f),
        [format!(
            "fmi2Terminate: at t = {} s the run ends in an episode of 7 unusual steps",
            16.0 * TS + TS
        )]
    );
    assert_eq!(f.reset(), OK);
    assert_eq!(ends(&f).len(), 1);
    assert_eq!((f.setup(0.0), f.enter_init(), f.exit_init()), (OK, OK, OK));
    step(&f, 0, (f64::NAN, 1.0));
    assert_eq!(f.reset(), OK);
    assert_eq!(
        ends(&f)[1],
        "fmi2Reset: at t = 0.0002 s the run ends in an episode of 1 unusual steps"
    );
}

#[test]
fn fmu_state_round_trips_continue_bit_identically() {
    let f = Fmu::ready("states");
    for k in 0..700 {
        step(&f, k, input(k));
    }
    let mut saved = std::ptr::null_mut();
    assert_eq!(f.get_state(&mut saved), OK);
    let reference: Vec<_> = (700..1400).map(|k| step(&f, k, input(k))).collect();

    // Restore the copy.
    assert_eq!(f.set_state(saved), OK);
    let again: Vec<_> = (700..1400).map(|k| step(&f, k, input(k))).collect();
    assert_eq!(again, reference);

    // Serialize, deserialize into another instance, continue there.
    let (s, blob) = f.serialize(saved);
    assert_eq!(s, OK);
    let other = Fmu::instantiate("other").unwrap();
    let mut restored = std::ptr::null_mut();
    assert_eq!(other.deserialize(&blob, &mut restored), OK);
    assert_eq!(other.set_state(restored), OK);
    let elsewhere: Vec<_> = (700..1400).map(|k| step(&other, k, input(k))).collect();
    assert_eq!(elsewhere, reference);
    assert_eq!(other.free_state(&mut restored), OK);
    assert!(restored.is_null());
    assert_eq!(f.free_state(&mut saved), OK);
}

#[test]
fn corrupt_state_blobs_give_error_and_leave_the_instance_usable() {
    let f = Fmu::ready("corrupt");
    for k in 0..100 {
        step(&f, k, input(k));
    }
    let mut saved = std::ptr::null_mut();
    assert_eq!(f.get_state(&mut saved), OK);
    let (_, blob) = f.serialize(saved);
    let mut flipped = blob.clone();
    flipped[blob.len() / 2] ^= 0x10;
    let mut wrong_version = blob.clone();
    wrong_version[6] ^= 1;
    for (what, bad) in [
        ("truncated", &blob[..blob.len() - 3]),
        ("bit flip", &flipped[..]),
        ("empty", &[][..]),
        ("version", &wrong_version[..]),
    ] {
        let mut target = std::ptr::null_mut();
        assert_eq!(f.deserialize(bad, &mut target), ERROR, "{what}");
        assert!(target.is_null(), "{what}");
        assert!(
            f.last_message().contains("fmi2DeSerializeFMUstate"),
            "{what}: {}",
            f.last_message()
        );
        // Usable again: restore the good state and continue.
        assert_eq!(f.set_state(saved), OK);
        assert_eq!(step(&f, 100, input(100)).0, OK);
        assert_eq!(f.set_state(saved), OK);
    }
    assert_eq!(f.free_state(&mut saved), OK);
}

#[test]
fn reset_reproduces_a_fresh_run() {
    let f = Fmu::ready("reset");
    let first: Vec<_> = (0..500).map(|k| step(&f, k, input(k))).collect();
    assert_eq!(f.set_real(&[Q], &[3.0]), OK);
    assert_eq!(f.terminate(), OK);
    assert_eq!(f.reset(), OK);
    assert_eq!(f.setup(0.0), OK);
    assert_eq!(f.enter_init(), OK);
    assert_eq!(f.exit_init(), OK);
    let second: Vec<_> = (0..500).map(|k| step(&f, k, input(k))).collect();
    assert_eq!(first, second);
}

#[test]
fn wrong_guid_and_fmu_type_give_no_instance() {
    use fmi2::api;
    use std::ffi::CString;
    let name = CString::new("x").unwrap();
    let guid = CString::new(fmi2::table::guid::<EstimatorFmu>()).unwrap();
    let wrong = CString::new("{00000000-0000-0000-0000-000000000000}").unwrap();
    let mut log = Box::<support::Log>::default();
    let cb = fmi2::ffi::CallbackFunctions {
        logger: support::logger(),
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: (&mut *log as *mut support::Log).cast(),
    };
    // SAFETY: NULL or NUL-terminated strings, NULL or callbacks whose log outlives every
    // instance; the one instance created is freed once, at the end.
    unsafe {
        assert!(api::instantiate::<EstimatorFmu>(
            name.as_ptr(),
            1,
            wrong.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(log.last().unwrap().2.contains("fmuGUID"));
        assert!(api::instantiate::<EstimatorFmu>(
            name.as_ptr(),
            0,
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(log.last().unwrap().2.contains("fmuType"));
        assert!(api::instantiate::<EstimatorFmu>(
            std::ptr::null(),
            1,
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(api::instantiate::<EstimatorFmu>(
            name.as_ptr(),
            1,
            guid.as_ptr(),
            std::ptr::null(),
            std::ptr::null(),
            0,
            0
        )
        .is_null());
    }
}

/// Tuned-looking parameters, other than the documented defaults in every group.
fn tuned() -> EstimatorParams {
    let mut p = EstimatorParams::DOCUMENTED;
    p.stiffness.a1 = 147.770736939896;
    p.torque_balance.friction_torque = 0.010983525022644084;
    p.process_noise = 2.1122064901828042e-4;
    p.measurement_noise = 5.390479656943713e-3;
    p
}

/// A `resources` directory under a path with a space, holding `parameters.json` = `text` if
/// given; the directory and its `file:` URI.
fn resources(text: Option<&str>) -> (tempfile::TempDir, std::path::PathBuf, String) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("my brake").join("resources");
    std::fs::create_dir_all(&dir).unwrap();
    if let Some(text) = text {
        std::fs::write(dir.join(estimator_fmu::PARAMETERS_FILE), text).unwrap();
    }
    let uri = format!("file://{}", dir.display()).replace(' ', "%20");
    (tmp, dir, uri)
}

#[test]
fn parameters_come_from_the_resources_and_reset_returns_to_them() {
    use estimator_fmu::parameters::to_json;
    let p = tuned();
    let (_tmp, dir, uri) = resources(Some(&to_json(&p)));
    let guid = fmi2::table::guid_of(&EstimatorFmu::new(&p));
    assert_ne!(guid, fmi2::table::guid::<EstimatorFmu>());

    // The documented defaults' GUID does not fit these start values.
    let default_guid = fmi2::table::guid::<EstimatorFmu>();
    let log = Fmu::instantiate_at("stale", &default_guid, Some(&uri))
        .err()
        .unwrap();
    let (status, _, message) = log.last().unwrap();
    assert_eq!(*status, ERROR);
    assert!(
        message.starts_with(&format!(
            "fmi2Instantiate: fmuGUID \"{default_guid}\" does not match this binary's {guid}"
        )),
        "{message}"
    );

    let f = Fmu::instantiate_at("tuned", &guid, Some(&uri)).unwrap();
    let file = dir.join("parameters.json");
    assert!(
        f.log.iter().any(|(s, _, m)| *s == OK
            && *m == format!("fmi2Instantiate: parameters from {}", file.display())),
        "{:?}",
        f.log
    );
    let vrs = [
        A3,
        estimator_fmu::vr::STIFFNESS_A1,
        estimator_fmu::vr::FRICTION_TORQUE,
        Q,
        estimator_fmu::vr::MEASUREMENT_NOISE,
    ];
    let start = [
        p.stiffness.a3,
        p.stiffness.a1,
        p.torque_balance.friction_torque,
        p.process_noise,
        p.measurement_noise,
    ];
    assert_eq!(f.setup(0.0), OK);
    assert_eq!(f.enter_init(), OK);
    assert_eq!(f.get_real(&vrs), (OK, start.to_vec()));
    assert_eq!(f.exit_init(), OK);
    let mut sensor = VirtualSensor::new(&p);
    let first: Vec<_> = (0..500).map(|k| step(&f, k, input(k))).collect();
    for (k, (s, out)) in first.iter().enumerate() {
        assert_eq!(*s, OK);
        let e = sensor.update(&p, input(k).0, input(k).1).reals();
        assert_eq!(
            out.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            e.map(f64::to_bits),
            "sample {k}"
        );
    }

    // Reset goes back to the parameters of the file, not to the documented defaults.
    assert_eq!(f.set_real(&[Q], &[3.0]), OK);
    assert_eq!(f.reset(), OK);
    assert_eq!(f.setup(0.0), OK);
    assert_eq!(f.enter_init(), OK);
    assert_eq!(f.get_real(&vrs), (OK, start.to_vec()));
    assert_eq!(f.exit_init(), OK);
    let second: Vec<_> = (0..500).map(|k| step(&f, k, input(k))).collect();
    assert_eq!(first, second);
}

#[test]
fn a_missing_or_bad_parameter_file_gives_no_instance_and_one_line_naming_it() {
    let guid = fmi2::table::guid::<EstimatorFmu>();
    let refused = |text: Option<&str>| {
        let (_tmp, dir, uri) = resources(text);
        let log = Fmu::instantiate_at("bad", &guid, Some(&uri)).err().unwrap();
        let (status, category, message) = log.last().unwrap().clone();
        assert_eq!((status, category.as_str()), (ERROR, "logStatusError"));
        let file = dir.join("parameters.json").display().to_string();
        let message = message
            .strip_prefix(&format!("fmi2Instantiate: {file}: "))
            .unwrap_or_else(|| panic!("{message}"))
            .to_owned();
        assert!(!message.contains('\n'), "{message}");
        message
    };
    assert_eq!(
        refused(None),
        "No such file or directory (os error 2); no instance created"
    );
    assert_eq!(
        refused(Some("{\"process_noise\": 2e-4,")),
        "EOF while parsing a value at line 1 column 23; no instance created"
    );
    assert_eq!(
        refused(Some("{\"measurement_noise\": 0}")),
        "measurement_noise = 0 must be > 0; no instance created"
    );
    assert_eq!(
        refused(Some("{\"proces_noise\": 2e-4}")),
        "unknown parameter 'proces_noise'; did you mean 'process_noise'?; no instance created"
    );
    assert_eq!(
        refused(Some("{\"gear_gain\": 1e-6}")),
        "gear_gain = 1e-6 must be > friction_load_coefficient = 2.62e-6; no instance created"
    );

    // A location that names no local directory cannot hold the file.
    let log = Fmu::instantiate_at("remote", &guid, Some("http://example.org/resources"))
        .err()
        .unwrap();
    assert_eq!(
        log.last().unwrap().2,
        "fmi2Instantiate: resource location \"http://example.org/resources\" is not a file: URI; EmbForceEstimator reads its resources from there; no instance created"
    );

    // No location at all: the documented defaults, said so.
    let f = Fmu::instantiate_at("none", &guid, None).unwrap();
    assert!(
        f.log.iter().any(|(_, _, m)| m
            == "fmi2Instantiate: no resource location, so the documented default parameters"),
        "{:?}",
        f.log
    );
    // A file of {} is the documented defaults too, with their GUID.
    let (_tmp, _, uri) = resources(Some("{}"));
    assert!(Fmu::instantiate_at("empty", &guid, Some(&uri)).is_ok());
}

/// The layout of the glue's FMU state (`fmi2::instance::Core`): postcard writes a struct as its
/// fields in order, so this mirror encodes to the same bytes.
#[derive(serde::Serialize, serde::Deserialize)]
struct Core {
    state: fmi2::State,
    time: f64,
    stop_time: Option<f64>,
    model: EstimatorFmu,
}

#[test]
fn a_crafted_state_blob_with_a_valid_checksum_cannot_install_unsafe_values() {
    use fmi2::Model;
    let (guid, version) = (
        fmi2::table::guid::<EstimatorFmu>(),
        EstimatorFmu::INFO.state_version,
    );
    let f = Fmu::ready("crafted");
    for k in 0..100 {
        step(&f, k, input(k));
    }
    let mut saved = std::ptr::null_mut();
    assert_eq!(f.get_state(&mut saved), OK);
    let (_, blob) = f.serialize(saved);
    let core: Core = fmi2::snapshot::deserialize(&blob, &guid, version).unwrap();
    let json = serde_json::to_value(&core.model).unwrap();
    // The untouched state re-encodes to the very blob: the mirror is faithful.
    assert_eq!(fmi2::snapshot::serialize(&core, &guid, version), blob);

    let crafted = |path: &[&str], value: f64| {
        let mut model = json.clone();
        let slot = path.iter().fold(&mut model, |v, key| &mut v[key]);
        // The filter's matrices are arrays of one element.
        *slot = if slot.is_array() {
            serde_json::json!([value])
        } else {
            value.into()
        };
        let core = Core {
            model: serde_json::from_value(model).unwrap(),
            ..fmi2::snapshot::deserialize(&blob, &guid, version).unwrap()
        };
        fmi2::snapshot::serialize(&core, &guid, version)
    };
    for (path, value, message) in [
        (
            &["params", "stiffness", "a0"][..],
            1.5,
            "stiffness_a0 = 1.5 must be in [0, 0.9999]",
        ),
        (
            &["params", "stiffness", "contact_angle"][..],
            -1e6,
            "contact_angle = -1e6 must be in [-1e3, 1e3]",
        ),
        (
            &["params", "sample_period"][..],
            1e-12,
            "sample_period = 1e-12 must be in [1e-5, 1]",
        ),
        (
            &["sensor", "filter", "x"][..],
            1e30,
            "estimator state x = 1e30",
        ),
        (
            &["sensor", "filter", "p"][..],
            -1.0,
            "estimator state P = -1",
        ),
        (
            &["detector", "output"][..],
            1e30,
            "estimator state fault detector output = 1e30",
        ),
        (
            &["detector", "correction"][..],
            -1e9,
            "estimator state fault detector correction = -1e9",
        ),
        (
            &["elapsed"][..],
            -1.0,
            "the previous step -1 s is not a finite positive time",
        ),
    ] {
        let mut target = std::ptr::null_mut();
        assert_eq!(
            f.deserialize(&crafted(path, value), &mut target),
            ERROR,
            "{path:?}"
        );
        assert!(target.is_null());
        let text = f.last_message();
        assert!(
            text.starts_with("fmi2DeSerializeFMUstate: ") && text.contains(message),
            "{text}"
        );
        assert_eq!(f.set_state(saved), OK);
    }
    // No instance can save the fatal state (only a caught panic enters it, no call leaves it).
    let fatal = Core {
        state: fmi2::State::Fatal,
        ..fmi2::snapshot::deserialize(&blob, &guid, version).unwrap()
    };
    let mut target = std::ptr::null_mut();
    assert_eq!(
        f.deserialize(
            &fmi2::snapshot::serialize(&fatal, &guid, version),
            &mut target
        ),
        ERROR
    );
    assert!(
        f.last_message().contains("fatal state"),
        "{}",
        f.last_message()
    );
    assert_eq!(f.set_state(saved), OK);
    // A crafted blob of safe values is a state like any other.
    let mut target = std::ptr::null_mut();
    let safe = crafted(&["params", "stiffness", "a0"], 0.5);
    assert_eq!(f.deserialize(&safe, &mut target), OK);
    assert_eq!(f.free_state(&mut target), OK);
    assert_eq!(f.free_state(&mut saved), OK);
}

#[test]
fn unsafe_parameters_are_refused_with_their_bound() {
    for (vr, value, message) in [
        (
            A0,
            1.5,
            "stiffness_a0 = 1.5 refused: must be in [0, 0.9999]",
        ),
        (
            A0,
            -3.0,
            "stiffness_a0 = -3.0 refused: must be in [0, 0.9999]",
        ),
        (
            A0,
            1.0,
            "stiffness_a0 = 1.0 refused: must be in [0, 0.9999]",
        ),
        (
            CONTACT,
            -1e6,
            "contact_angle = -1000000.0 refused: must be in [-1000, 1000]",
        ),
        (
            A1,
            -100.0,
            "stiffness_a1 = -100.0 refused: must be in [0, 1000000]",
        ),
        (
            PERIOD,
            1e-12,
            "sample_period = 1e-12 refused: must be in [0.00001, 1]",
        ),
    ] {
        let f = Fmu::instantiate("unsafe").unwrap();
        assert_eq!((f.setup(0.0), f.enter_init()), (OK, OK));
        assert_eq!(f.set_real(&[vr], &[value]), ERROR);
        assert_eq!(
            f.last_message(),
            format!("fmi2SetReal: {message} (value reference {vr})")
        );
    }
    // Each value within its bounds, together inconsistent: refused at fmi2ExitInitializationMode.
    let f = Fmu::instantiate("inconsistent").unwrap();
    assert_eq!((f.setup(0.0), f.enter_init()), (OK, OK));
    assert_eq!(f.set_real(&[ANGLE_LIMIT], &[10.0]), OK);
    assert_eq!(f.exit_init(), ERROR);
    assert_eq!(
        f.last_message(),
        "fmi2ExitInitializationMode: angle_limit = 10 must be > contact_angle = 16.375"
    );
}

#[test]
fn a_diverging_filter_restarts_from_the_stiffness_model_and_warns_once() {
    // A torque model gone wild (a gear gain of 1e-12 m) drives the fused estimate beyond
    // force_limit: every such step restarts the filter, the output stays plausible, and the
    // episode is logged once (the fault detector off: it would take the wild torque model
    // for a frozen encoder).
    let f = Fmu::instantiate("diverging").unwrap();
    assert_eq!((f.setup(0.0), f.enter_init()), (OK, OK));
    assert_eq!(f.set_real(&[GEAR_GAIN, FRICTION_LOAD], &[1e-12, 0.0]), OK);
    assert_eq!(f.set_integer(&[FAULT_DETECTION], &[0]), OK);
    assert_eq!(f.exit_init(), OK);
    let before = f.log.len();
    for k in 0..2000 {
        let (s, out) = step(&f, k, input(k));
        assert_eq!(s, WARNING, "step {k}");
        assert!(
            out[0].is_finite() && out[0].abs() <= 1e5,
            "step {k}: {}",
            out[0]
        );
        assert_eq!(f.get_integer(&[STATUS]), (OK, vec![4]));
    }
    let warnings = f.log.len() - before;
    assert_eq!(warnings, 1, "{:?}", &f.log[before..]);
    assert!(
        f.last_message().contains("estimator_status 4 (Diverged)"),
        "{}",
        f.last_message()
    );
}
