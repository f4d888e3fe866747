//! Stop requests from outside the process: SIGINT (Ctrl-C), SIGTERM (`kill`, a batch system's time limit) and
//! SIGHUP (a closed terminal, a dropped ssh session).
//!
//! The first request sets a flag that the time loop ([`crate::run::run`]) and a scene's settling phase read
//! between steps: the run ends after the step in progress, every observer closes its files (the Parquet tables,
//! the Rerun recording with its footer), and the program exits with [`EXIT_INTERRUPTED`]. A second request while
//! the outputs are being closed ends the process at once, with the same code, for a user who will not wait.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Exit code of a run or study ended by a stop request (`128 + SIGINT`, as shells report Ctrl-C).
pub const EXIT_INTERRUPTED: u8 = 130;

/// A stop request flag, set by a signal (see [`StopRequest::on_signals`]) or by the code that owns it.
#[derive(Clone, Debug, Default)]
pub struct StopRequest {
    flag: Arc<AtomicBool>,
}

impl StopRequest {
    /// A flag that only its owner sets (for tests and embedding).
    pub fn manual() -> Self {
        Self::default()
    }

    /// The flag set by SIGINT, SIGTERM and SIGHUP. The handler is process-wide, so this is called once, by the
    /// program's `main`; `program` names it in the messages.
    pub fn on_signals(program: &str) -> Result<Self, ctrlc::Error> {
        let request = Self::default();
        let flag = request.flag.clone();
        let program = program.to_string();
        ctrlc::set_handler(move || {
            if flag.swap(true, Ordering::SeqCst) {
                eprintln!("{program}: second stop request: exiting without closing the outputs");
                std::process::exit(i32::from(EXIT_INTERRUPTED));
            }
            eprintln!(
                "{program}: stop requested: ending after the current step and closing the outputs \
                 (send it again to exit at once)"
            );
        })?;
        Ok(request)
    }

    /// Asks the run to stop.
    pub fn request(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was requested.
    pub fn is_requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// The flag itself, for [`crate::run::run`].
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manual_request_is_seen_by_every_clone() {
        let a = StopRequest::manual();
        let b = a.clone();
        assert!(!b.is_requested());
        a.request();
        assert!(b.is_requested() && b.flag().load(Ordering::SeqCst));
    }
}
