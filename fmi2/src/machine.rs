//! The FMI 2.0 Co-Simulation state machine (standard section 4.2.4) and, as data, the states
//! in which each function may be called.

use serde::{Deserialize, Serialize};

/// The states an instance can be in. A step never stays in progress (`fmi2DoStep` is
/// synchronous), so `stepInProgress`, `stepFailed` and `stepCanceled` are never entered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    /// Entered whenever a call returns `fmi2Error`; left by `fmi2Reset` or `fmi2SetFMUstate`.
    Error,
    /// Entered when a call returns `fmi2Fatal` (a caught panic); only freeing is left.
    Fatal,
}

impl State {
    const fn bit(self) -> u8 {
        1 << self as u8
    }
}

const fn mask(states: &[State]) -> u8 {
    let mut m = 0;
    let mut i = 0;
    while i < states.len() {
        m |= states[i].bit();
        i += 1;
    }
    m
}

use State::*;
const ALL_BUT_FATAL: u8 = mask(&[
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    Error,
]);
const GETTERS: u8 = mask(&[InitializationMode, StepComplete, Terminated, Error]);
const SETTERS: u8 = mask(&[Instantiated, InitializationMode, StepComplete]);
const STATUS: u8 = mask(&[StepComplete, Terminated]);

/// The functions that take an instance, with the states in which each is legal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Function {
    SetDebugLogging,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFmuState,
    SetFmuState,
    FreeFmuState,
    SerializedFmuStateSize,
    SerializeFmuState,
    DeSerializeFmuState,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

impl Function {
    pub fn name(self) -> &'static str {
        use Function::*;
        match self {
            SetDebugLogging => "fmi2SetDebugLogging",
            SetupExperiment => "fmi2SetupExperiment",
            EnterInitializationMode => "fmi2EnterInitializationMode",
            ExitInitializationMode => "fmi2ExitInitializationMode",
            Terminate => "fmi2Terminate",
            Reset => "fmi2Reset",
            GetReal => "fmi2GetReal",
            GetInteger => "fmi2GetInteger",
            GetBoolean => "fmi2GetBoolean",
            GetString => "fmi2GetString",
            SetReal => "fmi2SetReal",
            SetInteger => "fmi2SetInteger",
            SetBoolean => "fmi2SetBoolean",
            SetString => "fmi2SetString",
            GetFmuState => "fmi2GetFMUstate",
            SetFmuState => "fmi2SetFMUstate",
            FreeFmuState => "fmi2FreeFMUstate",
            SerializedFmuStateSize => "fmi2SerializedFMUstateSize",
            SerializeFmuState => "fmi2SerializeFMUstate",
            DeSerializeFmuState => "fmi2DeSerializeFMUstate",
            GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            DoStep => "fmi2DoStep",
            CancelStep => "fmi2CancelStep",
            GetStatus => "fmi2GetStatus",
            GetRealStatus => "fmi2GetRealStatus",
            GetIntegerStatus => "fmi2GetIntegerStatus",
            GetBooleanStatus => "fmi2GetBooleanStatus",
            GetStringStatus => "fmi2GetStringStatus",
        }
    }

    /// The states in which the standard allows the call.
    fn legal_states(self) -> u8 {
        use Function::*;
        match self {
            SetDebugLogging
            | Reset
            | GetFmuState
            | SetFmuState
            | FreeFmuState
            | SerializedFmuStateSize
            | SerializeFmuState
            | DeSerializeFmuState => ALL_BUT_FATAL,
            SetupExperiment | EnterInitializationMode => mask(&[Instantiated]),
            ExitInitializationMode => mask(&[InitializationMode]),
            Terminate | DoStep => mask(&[StepComplete]),
            GetReal | GetInteger | GetBoolean | GetString | GetDirectionalDerivative => GETTERS,
            SetReal | SetInteger | SetBoolean | SetString | SetRealInputDerivatives => SETTERS,
            GetRealOutputDerivatives => mask(&[StepComplete, Terminated, Error]),
            // Legal only while a step is in progress, which never happens.
            CancelStep => 0,
            GetStatus | GetRealStatus | GetIntegerStatus | GetBooleanStatus | GetStringStatus => {
                STATUS
            }
        }
    }

    #[inline]
    pub fn is_legal_in(self, state: State) -> bool {
        self.legal_states() & state.bit() != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_matches_the_standard_for_key_calls() {
        assert!(Function::DoStep.is_legal_in(StepComplete));
        assert!(!Function::DoStep.is_legal_in(InitializationMode));
        assert!(!Function::ExitInitializationMode.is_legal_in(StepComplete));
        assert!(!Function::GetReal.is_legal_in(Instantiated));
        assert!(Function::GetReal.is_legal_in(Error));
        assert!(!Function::SetReal.is_legal_in(Terminated));
        assert!(Function::Reset.is_legal_in(Error));
        assert!(!Function::Reset.is_legal_in(Fatal));
        assert!([
            Instantiated,
            InitializationMode,
            StepComplete,
            Terminated,
            Error,
            Fatal
        ]
        .iter()
        .all(|&s| !Function::CancelStep.is_legal_in(s)));
    }
}
