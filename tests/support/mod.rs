//! A minimal FMI 2.0 master over the glue's C-shaped functions, for the Rust tests: it calls
//! exactly what the exported `fmi2*` symbols call, and records every log message.

#![allow(dead_code)]

use std::ffi::{c_char, c_void, CStr, CString};

use fmi2::api;
use fmi2::ffi::{CStatus, CallbackFunctions, CallbackLogger, Component, FmuState, CO_SIMULATION};
use fmi2::{table, Model};

pub const OK: CStatus = 0;
pub const WARNING: CStatus = 1;
pub const DISCARD: CStatus = 2;
pub const ERROR: CStatus = 3;

/// What the logger received: status, category, message.
pub type Log = Vec<(CStatus, String, String)>;

extern "C" fn record(
    env: *mut c_void,
    _name: *const c_char,
    status: CStatus,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: `env` is the `Log` a `Slave` owns in a box that outlives its instance, only
    // touched here while the FMU calls back (the test reads it between calls); the glue passes
    // NUL-terminated category and message strings, valid during the call.
    unsafe {
        assert!(!category.is_null(), "logger got a NULL category");
        let log = &mut *(env as *mut Log);
        let text = CStr::from_ptr(message).to_string_lossy().replace("%%", "%");
        log.push((
            status,
            CStr::from_ptr(category).to_string_lossy().into_owned(),
            text,
        ));
    }
}

/// The non-variadic recorder called through the variadic logger type: the FMU passes no
/// variadic arguments, and on this ABI the two calls are the same.
pub fn logger() -> CallbackLogger {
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
        >(record)
    })
}

pub struct Slave<M: Model> {
    pub c: Component,
    pub log: Box<Log>,
    _callbacks: Box<CallbackFunctions>,
    _model: std::marker::PhantomData<M>,
}

impl<M: Model> Slave<M> {
    /// Instantiated with the GUID of the default start values and no resource location.
    pub fn instantiate(name: &str) -> Option<Self> {
        Self::instantiate_at(name, &table::guid::<M>(), None).ok()
    }

    /// Instantiated with `guid` and the resource location URI `resources`; what was logged if
    /// fmi2Instantiate refused.
    pub fn instantiate_at(name: &str, guid: &str, resources: Option<&str>) -> Result<Self, Log> {
        let mut log = Box::<Log>::default();
        let callbacks = Box::new(CallbackFunctions {
            logger: logger(),
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: (&mut *log as *mut Log).cast(),
        });
        let name = CString::new(name).unwrap();
        let guid = CString::new(guid).unwrap();
        let resources = resources.map(|r| CString::new(r).unwrap());
        // SAFETY: NUL-terminated strings or NULL, and callbacks that live in the `Slave` with
        // the instance.
        let c = unsafe {
            api::instantiate::<M>(
                name.as_ptr(),
                CO_SIMULATION,
                guid.as_ptr(),
                resources.as_ref().map_or(std::ptr::null(), |r| r.as_ptr()),
                &*callbacks,
                0,
                1,
            )
        };
        if c.is_null() {
            return Err(*log);
        }
        Ok(Slave {
            c,
            log,
            _callbacks: callbacks,
            _model: std::marker::PhantomData,
        })
    }

    /// Instantiated, set up at t = 0, initialized.
    pub fn ready(name: &str) -> Self {
        let s = Self::instantiate(name).expect("instantiate");
        assert_eq!(s.setup(0.0), OK);
        assert_eq!(s.enter_init(), OK);
        assert_eq!(s.exit_init(), OK);
        s
    }

    pub fn setup(&self, start: f64) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::setup_experiment::<M>(self.c, 0, 0.0, start, 0, 0.0) }
    }
    pub fn enter_init(&self) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::enter_initialization_mode::<M>(self.c) }
    }
    pub fn exit_init(&self) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::exit_initialization_mode::<M>(self.c) }
    }
    pub fn do_step(&self, t: f64, h: f64) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::do_step::<M>(self.c, t, h, 1) }
    }
    pub fn terminate(&self) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::terminate::<M>(self.c) }
    }
    pub fn reset(&self) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::reset::<M>(self.c) }
    }
    pub fn set_real(&self, vr: &[u32], v: &[f64]) -> CStatus {
        assert_eq!(vr.len(), v.len());
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        unsafe { api::set_real::<M>(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn get_real(&self, vr: &[u32]) -> (CStatus, Vec<f64>) {
        let mut v = vec![0.0; vr.len()];
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        let s = unsafe { api::get_real::<M>(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        (s, v)
    }
    pub fn get_integer(&self, vr: &[u32]) -> (CStatus, Vec<i32>) {
        let mut v = vec![0; vr.len()];
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        let s = unsafe { api::get_integer::<M>(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        (s, v)
    }
    pub fn get_boolean(&self, vr: &[u32]) -> (CStatus, Vec<i32>) {
        let mut v = vec![0; vr.len()];
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        let s = unsafe { api::get_boolean::<M>(self.c, vr.as_ptr(), vr.len(), v.as_mut_ptr()) };
        (s, v)
    }
    pub fn set_integer(&self, vr: &[u32], v: &[i32]) -> CStatus {
        assert_eq!(vr.len(), v.len());
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        unsafe { api::set_integer::<M>(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn set_boolean(&self, vr: &[u32], v: &[i32]) -> CStatus {
        assert_eq!(vr.len(), v.len());
        // SAFETY: `self.c` is a live instance of `M`; both arrays hold `vr.len()` elements.
        unsafe { api::set_boolean::<M>(self.c, vr.as_ptr(), vr.len(), v.as_ptr()) }
    }
    pub fn cancel_step(&self) -> CStatus {
        // SAFETY: `self.c` is a live instance of `M`, freed only in `Drop`.
        unsafe { api::cancel_step::<M>(self.c) }
    }
    pub fn get_state(&self, state: &mut FmuState) -> CStatus {
        // SAFETY: a live instance and a writable slot holding NULL or a state of `M`.
        unsafe { api::get_fmu_state::<M>(self.c, state) }
    }
    pub fn set_state(&self, state: FmuState) -> CStatus {
        // SAFETY: a live instance; the callers pass states of `M` not yet freed.
        unsafe { api::set_fmu_state::<M>(self.c, state) }
    }
    pub fn free_state(&self, state: &mut FmuState) -> CStatus {
        // SAFETY: a live instance and a slot holding NULL or a state of `M`.
        unsafe { api::free_fmu_state::<M>(self.c, state) }
    }
    pub fn serialize(&self, state: FmuState) -> (CStatus, Vec<u8>) {
        let mut size = 0;
        // SAFETY: a live instance, a state of `M` (callers' promise) and a writable size.
        let s = unsafe { api::serialized_fmu_state_size::<M>(self.c, state, &mut size) };
        if s != OK {
            return (s, vec![]);
        }
        let mut bytes = vec![0u8; size];
        // SAFETY: as above, and `bytes` holds the `size` bytes announced.
        let s = unsafe {
            api::serialize_fmu_state::<M>(self.c, state, bytes.as_mut_ptr().cast(), size)
        };
        (s, bytes)
    }
    pub fn deserialize(&self, bytes: &[u8], state: &mut FmuState) -> CStatus {
        // SAFETY: a live instance, `bytes.len()` readable bytes and a writable slot holding
        // NULL or a state of `M`.
        unsafe {
            api::deserialize_fmu_state::<M>(self.c, bytes.as_ptr().cast(), bytes.len(), state)
        }
    }
    /// The last message logged, if any.
    pub fn last_message(&self) -> String {
        self.log
            .last()
            .map(|(_, _, m)| m.clone())
            .unwrap_or_default()
    }
}

impl<M: Model> Drop for Slave<M> {
    fn drop(&mut self) {
        // SAFETY: the instance is freed once, here, and never used afterwards.
        unsafe { api::free_instance::<M>(self.c) }
    }
}
