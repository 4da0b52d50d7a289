//! Standard output without panics. `println!` panics when stdout is a closed pipe
//! (`metaprl solve hanoi:12 | head -1`) or a full disk; here a closed pipe ends the command
//! quietly, as `cat` does, and any other write error is an error naming standard output.

use std::fmt;
use std::io::{self, Write};

/// The reader of our standard output went away: `main` exits quietly (status 0).
#[derive(Debug, thiserror::Error)]
#[error("standard output was closed")]
pub struct BrokenPipe;

fn map(e: io::Error) -> anyhow::Error {
    if e.kind() == io::ErrorKind::BrokenPipe {
        BrokenPipe.into()
    } else {
        anyhow::Error::new(e).context("writing to standard output")
    }
}

/// Write formatted text to stdout and flush it, so a full disk is reported here.
pub fn write(args: fmt::Arguments) -> anyhow::Result<()> {
    let mut out = io::stdout().lock();
    out.write_fmt(args).and_then(|()| out.flush()).map_err(map)
}

/// `println!` that returns an error instead of panicking (use with `?`).
macro_rules! outln {
    () => { $crate::cli::out::write(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::cli::out::write(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `print!` that returns an error instead of panicking (use with `?`).
macro_rules! out {
    ($($arg:tt)*) => { $crate::cli::out::write(format_args!($($arg)*)) };
}

pub(crate) use {out, outln};
