//! Ctrl-C support without new dependencies: [`sigint_flag`] installs (once) a SIGINT handler
//! through the C library's `signal(2)` that only sets an atomic flag. Pass the flag as
//! [`crate::SolveControl::stop`]; the IPOPT intermediate callback then returns `false`, IPOPT
//! stops with `UserRequestedStop`, and the best iterate is kept. Any caller may instead pass its
//! own `AtomicBool` and set it from elsewhere. The flag stays set after a Ctrl-C: store
//! `false` before starting another solve that should not stop at once.

use std::ffi::c_int;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

const SIGINT: c_int = 2;

static STOP: AtomicBool = AtomicBool::new(false);
static INSTALL: Once = Once::new();

extern "C" {
    fn signal(signum: c_int, handler: extern "C" fn(c_int)) -> usize;
}

/// Async-signal-safe: stores to an atomic only.
extern "C" fn on_sigint(_: c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// The process-wide Ctrl-C flag, with the handler installed on first call. A second Ctrl-C
/// while the flag is already set is also caught (the solve stops at its next iteration).
pub fn sigint_flag() -> &'static AtomicBool {
    INSTALL.call_once(|| {
        // SAFETY: installs a handler that only touches an atomic.
        unsafe {
            signal(SIGINT, on_sigint);
        }
    });
    &STOP
}
