//! Real-time options of the process: core pinning, SCHED_FIFO and mlockall. Each returns the
//! operating system's error with a hint; the supervisor warns and runs on without it.

use std::io;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

/// The flag [`stop_on_signals`] sets.
static STOP: OnceLock<&'static AtomicBool> = OnceLock::new();

extern "C" fn on_signal(_: libc::c_int) {
    if let Some(flag) = STOP.get() {
        flag.store(true, Ordering::Relaxed);
    }
}

/// SIGINT and SIGTERM set `flag` (for [`crate::runner::run`]'s shutdown). The handler only
/// stores to an atomic. No SA_RESTART, so a blocking wait returns on the signal. A second
/// call keeps the first flag.
pub fn stop_on_signals(flag: &'static AtomicBool) {
    let _ = STOP.set(flag);
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is valid; the handler is async-signal-safe (an atomic
        // load of an initialised OnceLock and an atomic store).
        unsafe {
            let mut action: libc::sigaction = core::mem::zeroed();
            action.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, core::ptr::null_mut());
        }
    }
}

/// Pins the calling thread to `cpu`.
///
/// # Errors
/// The OS error (`EINVAL` for a CPU that does not exist or is not allowed).
pub fn pin_to_cpu(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::from_raw_os_error(libc::EINVAL));
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU_SET writes inside it (cpu checked).
    let result = unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if result == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Takes `cpu` out of the calling thread's CPU set: every thread of the supervisor but the
/// tick's keeps off the tick's CPU (`--cpu`), so the logger and the black box never preempt
/// the tick. Leaves the set as it is when `cpu` is not in it or is the only CPU in it.
///
/// # Errors
/// The OS error of `sched_getaffinity` or `sched_setaffinity`; `EINVAL` for a CPU number past
/// `CPU_SETSIZE`.
pub fn avoid_cpu(cpu: usize) -> io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(io::Error::from_raw_os_error(libc::EINVAL));
    }
    let size = core::mem::size_of::<libc::cpu_set_t>();
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills it through a
    // valid pointer of its size; CPU_ISSET, CPU_COUNT and CPU_CLR stay inside it (cpu checked).
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, size, &mut set) != 0 {
            return Err(io::Error::last_os_error());
        }
        if !libc::CPU_ISSET(cpu, &set) || libc::CPU_COUNT(&set) <= 1 {
            return Ok(());
        }
        libc::CPU_CLR(cpu, &mut set);
        if libc::sched_setaffinity(0, size, &set) != 0 {
            return Err(io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Puts the calling thread under SCHED_FIFO at `priority` (1 to 99).
///
/// # Errors
/// The OS error: `EPERM` without CAP_SYS_NICE or an `RLIMIT_RTPRIO` (`ulimit -r`) of at least
/// `priority`; `EINVAL` for a priority out of range.
pub fn set_fifo(priority: i32) -> io::Result<()> {
    set_scheduler(libc::SCHED_FIFO, priority)
}

/// Sets the calling thread's scheduling policy and priority.
fn set_scheduler(policy: libc::c_int, priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: pthread_self is always valid for the calling thread; param is a valid pointer.
    let result = unsafe { libc::pthread_setschedparam(libc::pthread_self(), policy, &param) };
    if result == 0 {
        Ok(())
    } else {
        Err(io::Error::from_raw_os_error(result))
    }
}

/// Puts the calling thread under SCHED_IDLE, below every SCHED_OTHER thread of any nice value:
/// it runs only on CPU time nothing else wants. For what must never take CPU from the command
/// path (the live view and its viewers); threads it spawns afterwards inherit the policy.
/// Unprivileged (lowering a thread's own priority needs no capability).
///
/// # Errors
/// The OS error of `pthread_setschedparam`.
pub fn set_idle() -> io::Result<()> {
    set_scheduler(libc::SCHED_IDLE, 0)
}

/// Locks all current and future pages of the process in RAM (no page faults in the loop).
///
/// # Errors
/// The OS error: `EPERM` without CAP_IPC_LOCK, `ENOMEM` over `RLIMIT_MEMLOCK` (`ulimit -l`).
pub fn lock_memory() -> io::Result<()> {
    // SAFETY: mlockall takes flags only.
    let result = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if result == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Applies the real-time options to the calling thread: pin it to `cpu`, SCHED_FIFO at
/// `fifo_priority`, `mlockall` with `lock_memory`. Each one the system does not permit is a
/// warning naming the option and a hint, and the thread runs without it (a supervisor that
/// runs unpinned is better than none). Call it on the tick thread after spawning helper
/// threads (they would inherit the CPU and the policy).
pub fn apply_thread_options(cpu: Option<usize>, fifo_priority: Option<i32>, lock_memory: bool) {
    if let Some(cpu) = cpu {
        match pin_to_cpu(cpu) {
            Ok(()) => tracing::info!(cpu, "tick thread pinned"),
            Err(e) => {
                tracing::warn!(cpu, error = %e, hint = hint(&e), "cannot pin; running unpinned")
            }
        }
    }
    if let Some(priority) = fifo_priority {
        match set_fifo(priority) {
            Ok(()) => tracing::info!(priority, "tick thread under SCHED_FIFO"),
            Err(e) => {
                tracing::warn!(priority, error = %e, hint = hint(&e), "cannot use SCHED_FIFO; running SCHED_OTHER")
            }
        }
    }
    if lock_memory {
        match self::lock_memory() {
            Ok(()) => tracing::info!("memory locked (mlockall)"),
            Err(e) => {
                tracing::warn!(error = %e, hint = hint(&e), "cannot mlockall; pages may fault")
            }
        }
    }
}

/// A person's hint for an error of one of these calls.
pub fn hint(error: &io::Error) -> &'static str {
    match error.raw_os_error() {
        Some(libc::EPERM) => {
            "not permitted: run with CAP_SYS_NICE / CAP_IPC_LOCK or raise ulimit -r / ulimit -l"
        }
        Some(libc::ENOMEM) => "over the memory-lock limit: raise ulimit -l",
        Some(libc::EINVAL) => "invalid value for this machine",
        _ => "see the OS error",
    }
}

/// The host's CLOCK_MONOTONIC (ns): one clock for every process on the host, the clock reset
/// requests are stamped with (`ResetRequest::stamp_ns`); the one reader is `tipguard_ipc`'s.
pub use tipguard_ipc::monotonic_ns;

/// The host's clocks read back to back, for the black box's wall-clock times: CLOCK_MONOTONIC,
/// CLOCK_REALTIME, and the kernel's word on whether the wall clock is synchronised
/// (`adjtimex`, read only). A [`tipguard_blackbox::ClockSource`].
///
/// # Real-time
/// Not on the tick thread: the logger thread reads it at each black-box sync (three system
/// calls or vDSO reads, no allocation).
pub fn clock_anchor() -> tipguard_blackbox::ClockAnchor {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    let monotonic_ns = monotonic_ns();
    // SAFETY: clock_gettime writes one timespec through a valid pointer; CLOCK_REALTIME always
    // exists on Linux.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) } == 0;
    let realtime_ns = if ok {
        u64::try_from(ts.tv_sec)
            .unwrap_or(0)
            .saturating_mul(1_000_000_000)
            .saturating_add(u64::try_from(ts.tv_nsec).unwrap_or(0))
    } else {
        0
    };
    // SAFETY: all-zero bytes are a valid `timex` (integers only); with `modes` 0 adjtimex only
    // reads the kernel's clock state into it, through a valid pointer.
    let mut tx: libc::timex = unsafe { std::mem::zeroed() };
    // SAFETY: as above: a valid, exclusive pointer to a `timex` that lives across the call.
    let state = unsafe { libc::adjtimex(&mut tx) };
    // `c_long`: 64 bits here, 32 on a 32-bit board, so the conversion is not useless there.
    #[allow(clippy::useless_conversion)]
    let (synchronised, max_error_us) = if state < 0 {
        (false, -1)
    } else {
        (
            state != libc::TIME_ERROR && tx.status & libc::STA_UNSYNC == 0,
            i64::from(tx.maxerror),
        )
    };
    tipguard_blackbox::ClockAnchor {
        monotonic_ns,
        realtime_ns,
        synchronised,
        max_error_us,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The calling thread's scheduling policy.
    fn policy() -> i32 {
        let mut param = libc::sched_param { sched_priority: 0 };
        let mut policy = 0;
        // SAFETY: pthread_self is valid; both pointers are to live locals.
        let r =
            unsafe { libc::pthread_getschedparam(libc::pthread_self(), &mut policy, &mut param) };
        assert_eq!(r, 0);
        policy
    }

    #[test]
    fn an_idle_thread_is_under_sched_idle_and_so_are_the_threads_it_starts() {
        std::thread::spawn(|| {
            assert_eq!(policy(), libc::SCHED_OTHER);
            set_idle().unwrap();
            assert_eq!(policy(), libc::SCHED_IDLE);
            let child = std::thread::spawn(policy).join().unwrap();
            assert_eq!(
                child,
                libc::SCHED_IDLE,
                "inherited by the threads it spawns"
            );
        })
        .join()
        .unwrap();
        assert_eq!(policy(), libc::SCHED_OTHER, "only the calling thread");
    }

    /// The CPUs the calling thread may run on.
    fn allowed() -> Vec<usize> {
        // SAFETY: as in `avoid_cpu`: a zeroed set filled by sched_getaffinity, read in bounds.
        unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            assert_eq!(
                libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set),
                0
            );
            (0..libc::CPU_SETSIZE as usize)
                .filter(|&c| libc::CPU_ISSET(c, &set))
                .collect()
        }
    }

    #[test]
    fn a_thread_that_avoids_the_tick_cpu_runs_on_the_others_unless_it_is_the_only_one() {
        std::thread::spawn(|| {
            let before = allowed();
            let tick_cpu = before[0];
            avoid_cpu(tick_cpu).unwrap();
            let after = allowed();
            if before.len() > 1 {
                assert!(!after.contains(&tick_cpu), "{before:?} -> {after:?}");
                assert_eq!(after.len(), before.len() - 1);
            } else {
                assert_eq!(after, before, "a thread is never left without a CPU");
            }
            // The last CPU is never taken away.
            for &cpu in &after[..after.len() - 1] {
                avoid_cpu(cpu).unwrap();
            }
            assert_eq!(allowed().len(), 1);
            let last = allowed()[0];
            avoid_cpu(last).unwrap();
            assert_eq!(allowed(), vec![last]);
            assert!(avoid_cpu(libc::CPU_SETSIZE as usize).is_err());
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_clock_anchor_reads_both_clocks_together() {
        let before = monotonic_ns();
        let anchor = clock_anchor();
        let after = monotonic_ns();
        assert!(before <= anchor.monotonic_ns && anchor.monotonic_ns <= after);
        let wall = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        assert!(anchor.realtime_ns <= wall && wall - anchor.realtime_ns < 1_000_000_000);
    }
}
