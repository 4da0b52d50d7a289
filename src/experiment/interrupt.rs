//! SIGINT, SIGTERM and SIGHUP (Ctrl-C, `timeout`, a batch scheduler, a closed terminal), all
//! handled the same way: the first one sets a flag that every long loop polls (each rollout
//! step and minibatch of a PPO update, each step of an evaluation episode, each benchmark
//! round), so training abandons the unit in progress, saves the resumable state from before it
//! and exits with 128 + the signal's number (130, 143, 129), and everything else stops within a
//! fraction of a second with that code too; a second signal exits at once. A command with
//! nothing to save and no loop to poll (reading lines) exits on the first.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The first signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);
/// Exit on the first signal ([`exit_at_first_signal`]).
static AT_ONCE: AtomicBool = AtomicBool::new(false);

/// Route the three signals to the flag (call once, at the start of `main`).
pub fn install_handler() -> std::io::Result<()> {
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
    std::thread::spawn(move || {
        for sig in signals.forever() {
            if SIGNAL.swap(sig, Ordering::SeqCst) != 0 || AT_ONCE.load(Ordering::SeqCst) {
                // A second signal: the user insists.
                eprintln!("interrupted");
                std::process::exit(128 + sig);
            }
        }
    });
    Ok(())
}

/// From now on the first signal exits the process at once: for a command that waits where it
/// cannot poll (a blocking read) and has nothing to save.
pub fn exit_at_first_signal() {
    AT_ONCE.store(true, Ordering::SeqCst);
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

/// A unit of training (a PPO update, its rollout) abandoned on a signal: the run saves the state
/// from before it.
#[derive(Debug, thiserror::Error)]
#[error("interrupted: the update in progress was abandoned")]
pub struct Abandoned;

/// Work without a resumable state (an evaluation, a benchmark) stopped on a signal.
#[derive(Debug, thiserror::Error)]
#[error("interrupted: {0} stopped; nothing was written")]
pub struct Stopped(pub &'static str);

/// `Err(Stopped(what))` once a signal arrived.
pub fn check(what: &'static str) -> Result<(), Stopped> {
    if interrupted() { Err(Stopped(what)) } else { Ok(()) }
}
