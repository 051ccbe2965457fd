//! The host's CLOCK_MONOTONIC: the clock of every stamp on the wire (`SafetyCommand::stamp_ns`,
//! `ResetRequest::stamp_ns`, a local driver's `ImuSample::stamp_ns`), read by every process that
//! stamps or compares one. One reader for all of them (`std::time::Instant` reads the same
//! clock but its value cannot be sent to another process).

/// The host's CLOCK_MONOTONIC (ns).
///
/// # Real-time
/// Does not allocate, lock or block (a vDSO clock read).
#[inline]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer; CLOCK_MONOTONIC
    // always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    // Both fields are non-negative for CLOCK_MONOTONIC.
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_is_the_one_instant_reads_and_never_goes_back() {
        let a = monotonic_ns();
        let b = monotonic_ns();
        assert!(a > 0 && b >= a);
        std::thread::sleep(std::time::Duration::from_millis(5));
        assert!(monotonic_ns() - b >= 5_000_000);
    }
}
