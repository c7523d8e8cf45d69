//! The time limit of a search inside the node solves: a deadline set for the current thread
//! by the search around each relaxation and acceptance check ([`within`]), read by the long
//! loops (Clarabel's `time_limit`, the banded interior-point iterations, the conic attempt
//! chain), so that a limit stops the search promptly instead of after the node. An
//! interrupted solve is [`PlanError::Interrupted`] ([`interrupted`]), never a bound or an
//! answer: the search then reports `limit_reached`. A thread-local rather than a parameter of every
//! solver: the solvers below the search take no options, and rayon runs each oracle call
//! on one thread from start to end.

use crate::model::error::PlanError;
use std::cell::Cell;
use std::time::Instant;

thread_local! {
    static DEADLINE: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// Runs `f` with `deadline` as this thread's deadline (the previous one restored after).
pub(crate) fn within<T>(deadline: Option<Instant>, f: impl FnOnce() -> T) -> T {
    struct Restore(Option<Instant>);
    impl Drop for Restore {
        fn drop(&mut self) {
            DEADLINE.with(|d| d.set(self.0));
        }
    }
    let _restore = Restore(DEADLINE.with(|d| d.replace(deadline)));
    f()
}

/// Whether this thread's deadline has passed (never without one).
pub(crate) fn passed() -> bool {
    DEADLINE
        .with(|d| d.get())
        .is_some_and(|t| Instant::now() >= t)
}

/// Seconds left before this thread's deadline (0 once passed; infinite without one): the
/// value of Clarabel's `time_limit`.
pub(crate) fn remaining_secs() -> f64 {
    DEADLINE.with(|d| d.get()).map_or(f64::INFINITY, |t| {
        t.saturating_duration_since(Instant::now()).as_secs_f64()
    })
}

/// The message of a solve stopped by the deadline (the text of [`PlanError::Interrupted`]).
pub(crate) const INTERRUPTED: &str = "interrupted by the time limit (not a bound)";

/// The failure of a solve stopped by the deadline.
pub(crate) fn interrupted() -> PlanError {
    PlanError::Interrupted
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn deadline_is_scoped_to_the_call_and_thread() {
        assert!(!passed() && remaining_secs().is_infinite());
        let past = Instant::now();
        let later = Instant::now() + Duration::from_secs(3600);
        within(Some(past), || {
            assert!(passed() && remaining_secs() == 0.0);
            within(Some(later), || {
                assert!(!passed() && remaining_secs() > 3000.0)
            });
            assert!(passed());
            std::thread::spawn(|| assert!(!passed())).join().unwrap();
        });
        assert!(!passed());
    }
}
