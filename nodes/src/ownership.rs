//! One live process per role and prefix.
//!
//! Two planners must never command one robot, nor two bridges drive it. Each process claims its
//! role on its prefix by an advisory lock (`flock`) on a file named by both, held for the
//! process's life: the kernel releases it when the process ends, however it ends (a SIGKILL
//! included), so a restarted process claims the role again at once, and a second one started
//! while the first lives is refused with the owner's pid. The files live in `HRC_LOCK_DIR`, or
//! `hrc-locks` in the temporary directory.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};

/// A claimed role; dropping it (or the process ending) releases the role.
#[derive(Debug)]
pub struct RoleLock {
    _file: File,
    /// The lock file.
    pub path: PathBuf,
}

/// The folder of the lock files.
pub fn lock_dir() -> PathBuf {
    std::env::var_os("HRC_LOCK_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("hrc-locks"))
}

fn lock_path(prefix: &str, role: &str) -> Result<PathBuf> {
    let dir = lock_dir();
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let safe: String = prefix
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    Ok(dir.join(format!("{safe}.{role}.lock")))
}

fn open(path: &PathBuf) -> Result<File> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))
}

fn owner(file: &mut File) -> String {
    let mut s = String::new();
    let _ = file.rewind().and_then(|_| file.read_to_string(&mut s));
    match s.trim() {
        "" => "unknown pid".into(),
        pid => format!("pid {pid}"),
    }
}

/// Claim `role` on `prefix` for this process's life, or refuse naming the live owner.
pub fn claim(prefix: &str, role: &str) -> Result<RoleLock> {
    let path = lock_path(prefix, role)?;
    let mut file = open(&path)?;
    match file.try_lock() {
        Ok(()) => {
            file.set_len(0)?;
            file.rewind()?;
            write!(file, "{}", std::process::id())?;
            file.flush()?;
            Ok(RoleLock { _file: file, path })
        }
        Err(TryLockError::WouldBlock) => bail!(
            "{role} on prefix `{prefix}` is already running ({}; lock {}): one {role} per prefix",
            owner(&mut file),
            path.display()
        ),
        Err(TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
}

/// Refuse if a live process owns `role` on `prefix` (a check before starting one; the
/// process claims the role itself).
pub fn ensure_free(prefix: &str, role: &str) -> Result<()> {
    claim(prefix, role).map(drop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_role_is_owned_once_and_free_again_when_released() {
        let prefix = format!("hrc-test-own-{}", std::process::id());
        let a = claim(&prefix, "planner").unwrap();
        let e = claim(&prefix, "planner").unwrap_err().to_string();
        assert!(
            e.contains("already running") && e.contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        // Another role, or another prefix, is free.
        let _b = claim(&prefix, "perception").unwrap();
        let _c = claim(&format!("{prefix}-other"), "planner").unwrap();
        assert!(ensure_free(&prefix, "planner").is_err());
        drop(a);
        ensure_free(&prefix, "planner").unwrap();
        let _d = claim(&prefix, "planner").unwrap();
    }
}
