//! One writer per directory: an exclusive OS advisory lock (`flock(2)` on Unix, `LockFileEx` on
//! Windows) on `DIR/.metaprl.lock`, held as long as its [`DirLock`] lives. The kernel drops it
//! when the process ends however it ends (exit, panic, `kill -9`), so no stale lock is ever left
//! to clean up; the file stays behind, holding the last holder's pid for the next one's message.
//!
//! The standard library's `File::try_lock` (stable since Rust 1.89) is the same call the
//! `fs4` and `fd-lock` crates wrap, so no crate is needed for it.
//!
//! A shared lock lets several processes work in one directory at once while keeping out an
//! exclusive holder: `reproduce --run ID` workers of one plan share its output directory (each
//! holding its own run's directory exclusively), which a whole `reproduce` holds alone.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::user_error;

/// The lock file's name in a locked directory.
pub const FILE: &str = ".metaprl.lock";

/// A held lock on a directory (released on drop, or by the kernel when the process dies).
#[derive(Debug)]
pub struct DirLock {
    _file: File,
    path: PathBuf,
}

impl DirLock {
    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Who may hold a directory alongside.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// No one else: a writer of the directory's files.
    Exclusive,
    /// Other shared holders, no exclusive one.
    Shared,
}

/// Lock `dir` (created if missing) for this process, or a user error naming the pid that
/// holds it: `what` says what this process wanted to do there ("train into", "resume").
pub fn lock_dir(dir: &Path, mode: Mode, what: &str) -> Result<DirLock> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(FILE);
    let mut file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("opening the lock file {}", path.display()))?;
    let tried = match mode {
        Mode::Exclusive => file.try_lock(),
        Mode::Shared => file.try_lock_shared(),
    };
    match tried {
        Ok(()) => {}
        Err(TryLockError::WouldBlock) => {
            let holder = holder_pid(&mut file).map_or("an unknown pid".to_string(), |p| format!("pid {p}"));
            return Err(user_error(format!(
                "{} is in use by another metaprl process ({holder}, lock file {}): cannot {what} it while \
                 that process writes there; wait for it to finish or stop it, or choose another directory",
                dir.display(),
                path.display()
            )));
        }
        Err(TryLockError::Error(e)) => {
            return Err(anyhow::Error::new(e).context(format!("locking {}", path.display())));
        }
    }
    // Record who holds it. Shared holders each write theirs: the last one's pid is named.
    file.set_len(0)
        .and_then(|()| file.seek(SeekFrom::Start(0)).map(|_| ()))
        .and_then(|()| writeln!(file, "{}", std::process::id()))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(DirLock { _file: file, path })
}

/// The pid a lock file names, if it names one.
fn holder_pid(file: &mut File) -> Option<u32> {
    let mut text = String::new();
    file.seek(SeekFrom::Start(0)).ok()?;
    file.take(64).read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_exclusive_holder_is_refused_with_the_first_ones_pid() {
        let dir = tempfile::tempdir().unwrap();
        let first = lock_dir(dir.path(), Mode::Exclusive, "train into").unwrap();
        let err = lock_dir(dir.path(), Mode::Exclusive, "train into").unwrap_err();
        let msg = format!("{err:#}");
        assert!(err.is::<super::super::UserError>(), "{msg}");
        assert!(msg.contains(&format!("pid {}", std::process::id())), "{msg}");
        assert!(msg.contains("cannot train into"), "{msg}");
        // Shared holders keep out an exclusive one, not each other.
        drop(first);
        let a = lock_dir(dir.path(), Mode::Shared, "run in").unwrap();
        let _b = lock_dir(dir.path(), Mode::Shared, "run in").unwrap();
        assert!(lock_dir(dir.path(), Mode::Exclusive, "reproduce into").is_err());
        drop((a, _b));
        let again = lock_dir(dir.path(), Mode::Exclusive, "train into").unwrap();
        assert_eq!(again.path(), dir.path().join(FILE));
    }
}
