//! C types of the FMI 2.0 headers (`fmi2TypesPlatform.h`, `fmi2FunctionTypes.h`), with the
//! representations the official headers give them on linux64.

use std::ffi::{c_char, c_int, c_uint, c_void};

pub type Component = *mut c_void;
pub type ComponentEnvironment = *mut c_void;
pub type FmuState = *mut c_void;
pub type ValueReference = c_uint;
pub type Real = f64;
pub type Integer = c_int;
pub type Boolean = c_int;
pub type FmiString = *const c_char;
pub type Byte = c_char;
/// `fmi2Status`, `fmi2Type` and `fmi2StatusKind` are C enums: `unsigned int` on this platform.
pub type CStatus = c_uint;
pub type CType = c_uint;
pub type CStatusKind = c_uint;

pub const FMI2_TRUE: Boolean = 1;
pub const FMI2_FALSE: Boolean = 0;
pub const CO_SIMULATION: CType = 1;

/// `fmi2StatusKind` values.
pub const STATUS_KIND_LAST_SUCCESSFUL_TIME: CStatusKind = 2;
pub const STATUS_KIND_TERMINATED: CStatusKind = 3;

pub type CallbackLogger = Option<
    unsafe extern "C" fn(
        component_environment: ComponentEnvironment,
        instance_name: FmiString,
        status: CStatus,
        category: FmiString,
        message: FmiString,
        ...
    ),
>;
pub type CallbackAllocateMemory =
    Option<unsafe extern "C" fn(nobj: usize, size: usize) -> *mut c_void>;
pub type CallbackFreeMemory = Option<unsafe extern "C" fn(obj: *mut c_void)>;
pub type StepFinished =
    Option<unsafe extern "C" fn(component_environment: ComponentEnvironment, status: CStatus)>;

/// `fmi2CallbackFunctions`.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct CallbackFunctions {
    pub logger: CallbackLogger,
    pub allocate_memory: CallbackAllocateMemory,
    pub free_memory: CallbackFreeMemory,
    pub step_finished: StepFinished,
    pub component_environment: ComponentEnvironment,
}
