//! `fmi2Status` as a Rust type.

use crate::ffi::CStatus;

/// The status every FMI function returns; ordered by severity.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Status {
    Ok = 0,
    Warning = 1,
    Discard = 2,
    Error = 3,
    Fatal = 4,
}

impl Status {
    pub fn to_c(self) -> CStatus {
        self as CStatus
    }
}
