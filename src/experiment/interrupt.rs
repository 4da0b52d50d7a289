//! SIGINT, SIGTERM and SIGHUP (Ctrl-C, `timeout`, a batch scheduler, a closed terminal), all
//! handled the same way: the first one sets a flag that training loops poll between updates and
//! meta-iterations, so they finish the current one, save a resumable checkpoint and exit with
//! 128 + the signal's number (130, 143, 129); a second signal exits at once.

use std::sync::atomic::{AtomicI32, Ordering};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The first signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

/// Route the three signals to the flag (call once, at the start of `main`).
pub fn install_handler() -> std::io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::spawn(move || {
        for sig in signals.forever() {
            if SIGNAL.swap(sig, Ordering::SeqCst) != 0 {
                // A second signal: the user insists.
                std::process::exit(128 + sig);
            }
        }
    });
    Ok(())
}

/// Whether a signal asked the process to stop.
pub fn interrupted() -> bool {
    SIGNAL.load(Ordering::SeqCst) != 0
}

/// The exit status for the signal received (128 + its number; 130 if none, as for SIGINT).
pub fn exit_code() -> u8 {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => 128 + SIGINT as u8,
        sig => (128 + sig) as u8,
    }
}

/// Pretend a signal arrived (tests of the interrupted paths, without sending one).
pub fn raise_for_tests(sig: i32) {
    SIGNAL.store(sig, Ordering::SeqCst);
}

/// Training stopped on a signal after saving a resumable checkpoint.
#[derive(Debug, thiserror::Error)]
#[error(
    "interrupted: resumable checkpoint saved in {dir} after {steps} steps; continue with `metaprl train --resume {dir}`"
)]
pub struct Interrupted {
    pub dir: String,
    pub steps: u64,
}
