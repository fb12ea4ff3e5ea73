//! What the machine has left for the buffers of a computation, checked before
//! the work: a failed allocation aborts the host process (Python), so a
//! computation that cannot fit is refused with [`SprlError::OutOfMemory`]
//! instead. The headroom is the least of the address-space limit
//! (`RLIMIT_AS`) less the process's mapped size, the memory the kernel
//! reports available (with free swap), and a cgroup's limit less its use,
//! each less [`RESERVE`]. Read from `/proc` and `/sys` on Linux; elsewhere
//! unknown, and nothing is refused here.
use crate::error::{Result, SprlError};

/// Address space kept back for what is not counted: the allocator's arenas
/// (glibc reserves 64 MiB per thread that allocates), thread stacks, and the
/// interpreter's own growth.
pub const RESERVE: f64 = 256.0 * 1024.0 * 1024.0;

/// Buffers smaller than this are not checked (reading `/proc` costs tens of
/// microseconds, more than a small fit).
const CHECKED_FROM: f64 = 16.0 * 1024.0 * 1024.0;

/// The first number (in bytes, given `unit` bytes per count) on the line of
/// `text` that starts with `key`.
fn field(text: &str, key: &str, unit: f64) -> Option<f64> {
    let line = text.lines().find(|l| l.starts_with(key))?;
    let value: f64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
    Some(value * unit)
}

/// Bytes this process may still map or fill, or `None` when the platform
/// does not say (see the module docs).
pub fn headroom() -> Option<f64> {
    let read = |path: &str| std::fs::read_to_string(path).ok();
    let mut room: Option<f64> = None;
    let mut least = |bytes: Option<f64>| {
        if let Some(b) = bytes {
            room = Some(room.map_or(b, |r: f64| r.min(b)));
        }
    };
    // The soft address-space limit ("unlimited" does not parse) less the mapped size.
    let limit = read("/proc/self/limits").and_then(|t| field(&t, "Max address space", 1.0));
    let mapped = read("/proc/self/status").and_then(|t| field(&t, "VmSize:", 1024.0));
    least(limit.zip(mapped).map(|(l, v)| l - v));
    let meminfo = read("/proc/meminfo");
    let available = meminfo.as_deref().and_then(|t| field(t, "MemAvailable:", 1024.0));
    let swap = meminfo.as_deref().and_then(|t| field(t, "SwapFree:", 1024.0)).unwrap_or(0.0);
    least(available.map(|a| a + swap));
    // A cgroup v2 limit ("max" does not parse) less what the group uses.
    let cgroup = |f: &str| read(&format!("/sys/fs/cgroup/{f}")).and_then(|t| t.trim().parse::<f64>().ok());
    least(cgroup("memory.max").zip(cgroup("memory.current")).map(|(l, c)| l - c));
    room.map(|r| (r - RESERVE).max(0.0))
}

/// Refuses `bytes` for `what` when the machine has less left ([`headroom`]);
/// `advice` says what to change.
pub fn check_headroom(bytes: f64, what: &str, advice: &str) -> Result<()> {
    if bytes < CHECKED_FROM {
        return Ok(());
    }
    match headroom() {
        Some(room) if bytes > room => Err(SprlError::OutOfMemory {
            what: format!("{what} ({advice})"),
            bytes: bytes.min(usize::MAX as f64) as usize,
            available: Some(room as usize),
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_parse_from_proc_text() {
        let limits = "Max cpu time              unlimited            unlimited            seconds\n\
                      Max address space         4294967296           unlimited            bytes\n";
        assert_eq!(field(limits, "Max address space", 1.0), Some(4294967296.0));
        assert_eq!(field(limits, "Max cpu time", 1.0), None);
        assert_eq!(field("VmSize:\t  1024 kB\n", "VmSize:", 1024.0), Some(1024.0 * 1024.0));
        assert_eq!(field("MemTotal: 1 kB\n", "MemAvailable:", 1024.0), None);
    }

    /// On Linux the headroom is known, below what the machine has, and a
    /// buffer beyond it is refused with the headroom named.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_buffer_beyond_the_headroom_is_refused() {
        let room = headroom().expect("Linux reports available memory");
        assert!(room >= 0.0);
        match check_headroom(room + 2.0 * CHECKED_FROM, "a test buffer", "ask for less") {
            Err(SprlError::OutOfMemory { available: Some(a), bytes, .. }) => {
                assert!(bytes as f64 > a as f64);
            }
            other => panic!("expected OutOfMemory, got {other:?}"),
        }
        assert!(check_headroom(CHECKED_FROM / 2.0, "a small buffer", "").is_ok());
    }
}
