//! Units shared by every config and its type: the policy's durations are milliseconds in the
//! file and nanoseconds on the host clock. A leaf: it depends on nothing in the crate.

/// Nanoseconds per millisecond.
pub(crate) const NS_PER_MS: f64 = 1.0e6;

/// A millisecond duration to nanoseconds (validated finite and non-negative before).
pub(crate) fn ms_to_ns(ms: f64) -> u64 {
    // Rounded, saturating: validated durations are at most an hour, far inside u64.
    (ms * NS_PER_MS).round() as u64
}
