//! An actor dies with the supervisor that spawned it.
//!
//! The supervisor ([`crate::supervisor::ActorCommand`]) passes its own pid in
//! [`SUPERVISOR_PID_ENV`]. At start, [`die_with_supervisor`] asks the kernel for SIGKILL when the
//! parent goes (`PR_SET_PDEATHSIG`) and then checks that the parent is still that supervisor: a
//! supervisor that died between the spawn and the `prctl` has left the actor re-parented (to
//! init or a subreaper), and the actor ends at once with [`ParentError::Orphaned`] instead of
//! running on unsupervised. Guarantees:
//! - with the variable set, an actor never outlives its supervisor by more than the kernel's
//!   delivery of SIGKILL;
//! - without it (an actor started by hand), nothing is changed;
//! - a value that is not a pid is refused ([`ParentError::BadPid`]), not ignored.
//!
//! The kernel sends the signal when the parent **thread** that spawned the actor ends: the
//! supervisor spawns from the thread that runs its current-thread runtime, the thread of
//! `robrl up` itself, which ends only with the process.

use nix::sys::prctl;
use nix::sys::signal::Signal;
use nix::unistd::getppid;

/// The environment variable with the supervisor's pid.
pub const SUPERVISOR_PID_ENV: &str = "ROBRL_SUPERVISOR_PID";

/// Why an actor does not run on.
#[derive(Debug, thiserror::Error)]
pub enum ParentError {
    /// The variable does not hold a pid.
    #[error("{SUPERVISOR_PID_ENV}={value:?} is not a process id")]
    BadPid {
        /// What it holds.
        value: String,
    },
    /// The kernel refused the parent-death signal.
    #[error("setting the parent-death signal")]
    Prctl(#[source] nix::Error),
    /// The supervisor is gone already.
    #[error("the supervisor (pid {supervisor}) is gone: the parent is now pid {parent}")]
    Orphaned {
        /// The supervisor that spawned the actor.
        supervisor: i32,
        /// The parent now.
        parent: i32,
    },
}

/// The supervisor's pid in `value` (the variable's content), if any.
pub fn supervisor_pid(value: Option<&str>) -> Result<Option<i32>, ParentError> {
    let Some(value) = value else {
        return Ok(None);
    };
    match value.trim().parse::<i32>() {
        Ok(pid) if pid > 0 => Ok(Some(pid)),
        _ => Err(ParentError::BadPid {
            value: value.to_owned(),
        }),
    }
}

/// The check after `prctl`: the parent must still be `supervisor`.
pub fn check_parent(supervisor: i32, parent: i32) -> Result<(), ParentError> {
    if parent == supervisor {
        Ok(())
    } else {
        Err(ParentError::Orphaned { supervisor, parent })
    }
}

/// Arms the parent-death signal and checks the parent, if a supervisor spawned this process.
pub fn die_with_supervisor() -> Result<(), ParentError> {
    let value = std::env::var(SUPERVISOR_PID_ENV).ok();
    let Some(supervisor) = supervisor_pid(value.as_deref())? else {
        return Ok(());
    };
    prctl::set_pdeathsig(Signal::SIGKILL).map_err(ParentError::Prctl)?;
    check_parent(supervisor, getppid().as_raw())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_variable_names_a_positive_pid_or_nothing() {
        assert!(matches!(supervisor_pid(None), Ok(None)));
        assert!(matches!(supervisor_pid(Some("4242")), Ok(Some(4242))));
        for bad in ["", "x", "0", "-3", "99999999999"] {
            assert!(
                matches!(supervisor_pid(Some(bad)), Err(ParentError::BadPid { .. })),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn a_parent_other_than_the_supervisor_is_an_orphan() {
        assert!(check_parent(10, 10).is_ok());
        let err = check_parent(10, 1).expect_err("orphaned");
        assert_eq!(
            err.to_string(),
            "the supervisor (pid 10) is gone: the parent is now pid 1"
        );
    }
}
