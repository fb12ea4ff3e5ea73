//! Cooperative interruption of long computations. A host (the Python
//! binding) installs a check, for example "has the user pressed Ctrl-C";
//! the long loops call [`poll`] every few thousand steps and stop with
//! [`SprlError::Interrupted`] when it says so. Without a check, nothing
//! happens.
use crate::error::{Result, SprlError};
use std::sync::OnceLock;

static CHECK: OnceLock<fn() -> bool> = OnceLock::new();

/// Installs the host's check (once; later calls are ignored).
pub fn set_check(check: fn() -> bool) {
    let _ = CHECK.set(check);
}

/// `Err(Interrupted)` when the host's check says to stop.
pub fn poll() -> Result<()> {
    match CHECK.get() {
        Some(check) if check() => Err(SprlError::Interrupted),
        _ => Ok(()),
    }
}

/// Calls [`poll`] on every `every`-th `count`.
#[inline]
pub(crate) fn poll_every(count: usize, every: usize) -> Result<()> {
    if count.is_multiple_of(every) {
        poll()
    } else {
        Ok(())
    }
}
