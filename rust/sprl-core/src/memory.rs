//! What the machine has left for the buffers of a computation, checked before
//! the work: a failed allocation aborts the host process (Python), so a
//! computation that cannot fit is refused with [`SprlError::OutOfMemory`]
//! instead. The headroom is the least of the address-space limit
//! (`RLIMIT_AS`) less the process's mapped size, the memory the kernel
//! reports available (with free swap), and each memory cgroup limit on the
//! process's path less its use (v2 or v1), less [`RESERVE`]. Read from `/proc` and `/sys` on Linux; elsewhere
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
    least(cgroup_room(&read));
    room.map(|r| (r - RESERVE).max(0.0))
}

/// Room under the memory cgroup limits of this process (v2, or v1's memory controller) at every level of
/// its path: each limit less its usage, without the inactive file cache the kernel reclaims first. No
/// limit ("max", or v1's huge default) is no bound.
fn cgroup_room(read: &impl Fn(&str) -> Option<String>) -> Option<f64> {
    let mut room: Option<f64> = None;
    for line in read("/proc/self/cgroup")?.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(_), Some(controllers), Some(path)) = (parts.next(), parts.next(), parts.next()) else { continue };
        let (base, limit, usage, cache) = if controllers.is_empty() {
            ("/sys/fs/cgroup", "memory.max", "memory.current", "inactive_file ")
        } else if controllers.split(',').any(|c| c == "memory") {
            ("/sys/fs/cgroup/memory", "memory.limit_in_bytes", "memory.usage_in_bytes", "total_inactive_file ")
        } else {
            continue;
        };
        let mut dir = path.trim_end_matches('/').to_string();
        loop {
            let at = |file: &str| read(&format!("{base}{dir}/{file}"));
            let number = |file: &str| at(file).and_then(|t| t.trim().parse::<f64>().ok());
            if let (Some(l), Some(u)) = (number(limit), number(usage)) {
                let reclaimable = at("memory.stat").and_then(|t| field(&t, cache, 1.0)).unwrap_or(0.0);
                let r = l - (u - reclaimable).max(0.0);
                room = Some(room.map_or(r, |x: f64| x.min(r)));
            }
            match dir.rfind('/') {
                Some(i) => dir.truncate(i),
                None => break,
            }
        }
    }
    room
}

/// Refuses `bytes` for `what` when the machine has less left ([`headroom`]);
/// `advice` says what to change.
pub fn check_headroom(bytes: f64, what: &str, advice: &str) -> Result<()> {
    if bytes < CHECKED_FROM {
        return Ok(());
    }
    match headroom() {
        Some(room) if bytes > room => Err(SprlError::OutOfMemory {
            what: what.to_string(),
            bytes: bytes.min(usize::MAX as f64) as usize,
            available: Some(room as usize),
            advice: advice.to_string(),
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A failed allocation (here an impossible one) is the typed error without a headroom.
    #[test]
    fn an_allocation_failure_is_out_of_memory_without_a_headroom() {
        match crate::error::try_zeros("a test buffer", usize::MAX / 4) {
            Err(SprlError::OutOfMemory { available: None, ref advice, .. }) => assert!(advice.contains("fewer rows")),
            other => panic!("expected OutOfMemory, got {:?}", other.map(|v| v.len())),
        }
    }

    /// A v2 limit two levels up binds, the file cache counts as free, and "max" is no limit.
    #[test]
    fn cgroup_limits_bind_along_the_path() {
        let files = |path: &str| -> Option<String> {
            Some(
                match path {
                    "/proc/self/cgroup" => "0::/a/b\n",
                    "/sys/fs/cgroup/a/b/memory.max" => "max\n",
                    "/sys/fs/cgroup/a/b/memory.current" => "100\n",
                    "/sys/fs/cgroup/a/memory.max" => "1000\n",
                    "/sys/fs/cgroup/a/memory.current" => "900\n",
                    "/sys/fs/cgroup/a/memory.stat" => "anon 500\ninactive_file 300\n",
                    _ => return None,
                }
                .to_string(),
            )
        };
        assert_eq!(cgroup_room(&files), Some(1000.0 - 600.0));
        let v1 = |path: &str| -> Option<String> {
            Some(
                match path {
                    "/proc/self/cgroup" => "4:memory:/job\n0::/\n",
                    "/sys/fs/cgroup/memory/job/memory.limit_in_bytes" => "2048",
                    "/sys/fs/cgroup/memory/job/memory.usage_in_bytes" => "1024",
                    _ => return None,
                }
                .to_string(),
            )
        };
        assert_eq!(cgroup_room(&v1), Some(1024.0));
        assert_eq!(cgroup_room(&|_: &str| None), None);
    }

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
