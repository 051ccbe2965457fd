//! CLOCK_MONOTONIC in nanoseconds: the one time base shared by every process of the benchmark
//! (`std::time::Instant` reads the same clock but cannot be sent to another process).

use std::io;

/// CLOCK_MONOTONIC of the host, ns: the wire's clock, read by `tipguard_ipc`'s one reader.
pub use tipguard_ipc::monotonic_ns;

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` (an absolute deadline: no drift from
/// the time spent between calls); returns at once if it has passed. A signal ends the sleep
/// early; the caller checks its own stop flag.
///
/// # Real-time
/// Blocks until the deadline; does not allocate or lock.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            core::ptr::null_mut(),
        )
    };
}

/// Sets the calling thread's timer slack (ns). Linux lets a SCHED_OTHER thread's timers fire
/// up to 50 us late by default to batch wake-ups; a 10 kHz publisher (100 us period) must not.
///
/// # Errors
/// The OS error of `prctl`.
pub fn set_timer_slack_ns(slack_ns: u64) -> io::Result<()> {
    // SAFETY: PR_SET_TIMERSLACK takes one unsigned long argument.
    let result = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack_ns as libc::c_ulong) };
    if result == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_never_goes_back() {
        let mut last = monotonic_ns();
        for _ in 0..10_000 {
            let now = monotonic_ns();
            assert!(now >= last);
            last = now;
        }
    }

    #[test]
    fn sleeping_until_a_past_deadline_returns() {
        sleep_until_ns(0);
        let deadline = monotonic_ns() + 1_000_000;
        sleep_until_ns(deadline);
        assert!(monotonic_ns() >= deadline);
    }
}
