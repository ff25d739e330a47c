//! What went wrong, typed: which integrator, which SUNDIALS call or return flag, and the
//! flags' names as the user reads them.

use std::ffi::c_int;
use std::fmt;
use sundials_sys as sys;

/// Which SUNDIALS integrator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// CVODE (BDF for ODEs).
    Cvode,
    /// IDA (BDF for DAEs).
    Ida,
}

impl fmt::Display for Integrator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Integrator::Cvode => "CVODE",
            Integrator::Ida => "IDA",
        })
    }
}

/// Why an integration stopped.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// The integrator that stopped.
    pub integrator: Integrator,
    /// SUNDIALS' return flag, e.g. `CV_TOO_MUCH_WORK` = -1.
    pub code: i32,
    /// The flag's name and what it means, e.g. `CV_TOO_MUCH_WORK: max_steps reached ...`.
    pub flag: &'static str,
    /// The time reached.
    pub t: f64,
    /// What the callbacks and SUNDIALS said.
    pub detail: String,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} stopped at t = {} ({}): {}",
            self.integrator, self.t, self.flag, self.detail
        )
    }
}

impl std::error::Error for Failure {}

/// Why setting up an integrator failed.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// An input's length does not match the state's.
    Lengths {
        /// Which inputs may be at fault, e.g. `pattern or tolerance`.
        what: &'static str,
    },
    /// SUNDIALS could not create an object (out of memory).
    Create {
        /// What was being created: the constructor's name, or a description.
        what: &'static str,
    },
    /// A SUNDIALS set-up call returned a negative flag.
    Call {
        /// The function's name, e.g. `CVodeSetMaxOrd`.
        call: &'static str,
        /// Its return flag.
        flag: i32,
    },
    /// IDA found no consistent initial values.
    InitialValues(Failure),
    /// A set-up that cannot run on a state distributed over ranks.
    Distributed {
        /// What is not supported, e.g. the linear solver asked for.
        what: &'static str,
    },
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::Lengths { what } => write!(f, "{what} length does not match the state"),
            SetupError::Create { what } => write!(f, "{what} failed"),
            SetupError::Call { call, flag } => write!(f, "{call} failed with flag {flag}"),
            SetupError::InitialValues(e) => {
                write!(f, "IDA's consistent initial values failed: {e}")
            }
            SetupError::Distributed { what } => {
                write!(f, "{what} cannot run on a distributed state")
            }
        }
    }
}

impl std::error::Error for SetupError {}

/// `Ok` for a non-negative flag of the set-up call `call`, else the typed error.
pub(super) fn check(flag: c_int, call: &'static str) -> Result<(), SetupError> {
    if flag < 0 {
        Err(SetupError::Call { call, flag })
    } else {
        Ok(())
    }
}

/// `Ok(ptr)` for an object SUNDIALS created, `Err` naming `what` if it returned null.
pub(super) fn created<T>(ptr: *mut T, what: &'static str) -> Result<*mut T, SetupError> {
    if ptr.is_null() {
        Err(SetupError::Create { what })
    } else {
        Ok(ptr)
    }
}

/// The name and meaning of a CVODE return flag.
pub(super) fn cvode_flag_name(flag: c_int) -> &'static str {
    match flag {
        sys::CV_TOO_MUCH_WORK => "CV_TOO_MUCH_WORK: max_steps reached before the output time",
        sys::CV_TOO_MUCH_ACC => "CV_TOO_MUCH_ACC: the tolerances are too tight for the arithmetic",
        sys::CV_ERR_FAILURE => {
            "CV_ERR_FAILURE: repeated error-test failures, or the step fell to its minimum"
        }
        sys::CV_CONV_FAILURE => "CV_CONV_FAILURE: repeated Newton convergence failures",
        sys::CV_LINIT_FAIL => "CV_LINIT_FAIL",
        sys::CV_LSETUP_FAIL => "CV_LSETUP_FAIL: the Newton-matrix setup failed unrecoverably",
        sys::CV_LSOLVE_FAIL => "CV_LSOLVE_FAIL: the linear solve failed unrecoverably",
        sys::CV_RHSFUNC_FAIL => "CV_RHSFUNC_FAIL: the right-hand side failed unrecoverably",
        sys::CV_FIRST_RHSFUNC_ERR => {
            "CV_FIRST_RHSFUNC_ERR: the right-hand side failed at the first call"
        }
        sys::CV_REPTD_RHSFUNC_ERR => {
            "CV_REPTD_RHSFUNC_ERR: repeated recoverable right-hand-side failures"
        }
        sys::CV_UNREC_RHSFUNC_ERR => {
            "CV_UNREC_RHSFUNC_ERR: a recoverable right-hand-side failure could not be recovered"
        }
        sys::CV_MEM_FAIL => "CV_MEM_FAIL",
        sys::CV_ILL_INPUT => "CV_ILL_INPUT",
        sys::CV_TOO_CLOSE => "CV_TOO_CLOSE: the output time is too close to the start",
        _ => "CVODE failure",
    }
}

/// The name and meaning of an IDA return flag.
pub(super) fn ida_flag_name(flag: c_int) -> &'static str {
    match flag {
        sys::IDA_TOO_MUCH_WORK => "IDA_TOO_MUCH_WORK: max_steps reached before the output time",
        sys::IDA_TOO_MUCH_ACC => "IDA_TOO_MUCH_ACC: the tolerances are too tight",
        sys::IDA_ERR_FAIL => "IDA_ERR_FAIL: repeated error-test failures",
        sys::IDA_CONV_FAIL => "IDA_CONV_FAIL: repeated Newton convergence failures",
        sys::IDA_LSETUP_FAIL => "IDA_LSETUP_FAIL",
        sys::IDA_LSOLVE_FAIL => "IDA_LSOLVE_FAIL",
        sys::IDA_RES_FAIL => "IDA_RES_FAIL: the residual failed unrecoverably",
        sys::IDA_REP_RES_ERR => "IDA_REP_RES_ERR: repeated recoverable residual failures",
        sys::IDA_CONSTR_FAIL => "IDA_CONSTR_FAIL",
        sys::IDA_FIRST_RES_FAIL => "IDA_FIRST_RES_FAIL: the residual failed at the first call",
        sys::IDA_LINESEARCH_FAIL => "IDA_LINESEARCH_FAIL: the initial-condition line search failed",
        sys::IDA_NO_RECOVERY => "IDA_NO_RECOVERY: the initial-condition solver could not recover",
        _ => "IDA failure",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_integrator() {
        let f = Failure {
            integrator: Integrator::Ida,
            code: sys::IDA_TOO_MUCH_WORK,
            flag: ida_flag_name(sys::IDA_TOO_MUCH_WORK),
            t: 0.5,
            detail: "no further detail".into(),
        };
        assert_eq!(
            f.to_string(),
            "IDA stopped at t = 0.5 (IDA_TOO_MUCH_WORK: max_steps reached before the output \
             time): no further detail"
        );
        let f = Failure {
            integrator: Integrator::Cvode,
            ..f
        };
        assert!(f.to_string().starts_with("CVODE stopped at t = 0.5 ("));
    }

    #[test]
    fn set_up_errors_read_as_before() {
        assert_eq!(
            check(-22, "CVodeSetMaxOrd").unwrap_err().to_string(),
            "CVodeSetMaxOrd failed with flag -22"
        );
        assert_eq!(
            SetupError::Create {
                what: "N_VNew_Serial"
            }
            .to_string(),
            "N_VNew_Serial failed"
        );
        assert_eq!(
            SetupError::Lengths {
                what: "pattern or tolerance"
            }
            .to_string(),
            "pattern or tolerance length does not match the state"
        );
    }

    #[test]
    fn ida_flags_are_named_by_their_values() {
        for (flag, name) in [
            (sys::IDA_CONSTR_FAIL, "IDA_CONSTR_FAIL"),
            (sys::IDA_FIRST_RES_FAIL, "IDA_FIRST_RES_FAIL"),
            (sys::IDA_LINESEARCH_FAIL, "IDA_LINESEARCH_FAIL"),
            (sys::IDA_NO_RECOVERY, "IDA_NO_RECOVERY"),
        ] {
            assert!(ida_flag_name(flag).starts_with(name), "{flag}");
        }
    }
}
