//! Sample-rate detection from stamps.

/// The sample rate of a trial as detected from its stamps.
///
/// The nominal interval is the median of the stamp differences, so that a few gaps or a
/// jittery clock do not move it; gaps are intervals longer than 1.5 times the median.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRate {
    /// Median interval between consecutive stamps, in ns (10,000,000 at 100 Hz).
    pub median_dt_ns: u64,
    /// Shortest interval, in ns.
    pub min_dt_ns: u64,
    /// Longest interval, in ns.
    pub max_dt_ns: u64,
    /// Number of intervals longer than [`SampleRate::GAP_FACTOR`] times the median.
    pub gaps: usize,
}

impl SampleRate {
    /// An interval longer than this many median intervals counts as a gap.
    pub const GAP_FACTOR: f64 = 1.5;

    /// Detects the rate from strictly increasing stamps; `None` for fewer than two stamps or
    /// stamps that do not strictly increase.
    pub fn detect(stamps_ns: &[u64]) -> Option<SampleRate> {
        if stamps_ns.len() < 2 {
            return None;
        }
        let mut dts: Vec<u64> = Vec::with_capacity(stamps_ns.len() - 1);
        for w in stamps_ns.windows(2) {
            if w[1] <= w[0] {
                return None;
            }
            dts.push(w[1] - w[0]);
        }
        let (min_dt_ns, max_dt_ns) = dts
            .iter()
            .fold((u64::MAX, 0), |(lo, hi), &d| (lo.min(d), hi.max(d)));
        let mid = dts.len() / 2;
        let median_dt_ns = *dts.select_nth_unstable(mid).1;
        let limit = median_dt_ns as f64 * Self::GAP_FACTOR;
        let gaps = dts.iter().filter(|&&d| d as f64 > limit).count();
        Some(SampleRate {
            median_dt_ns,
            min_dt_ns,
            max_dt_ns,
            gaps,
        })
    }

    /// Nominal rate in Hz (1e9 / median interval): 100.0 for BorealTC and simulated trials.
    pub fn hz(&self) -> f64 {
        1e9 / self.median_dt_ns as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_100_hz_despite_a_gap_and_jitter() {
        let mut s: Vec<u64> = (0..100).map(|i| i * 10_000_000).collect();
        s[50] += 300_000; // jitter
        for x in s.iter_mut().skip(80) {
            *x += 50_000_000; // one 60 ms gap
        }
        let r = SampleRate::detect(&s).unwrap();
        assert_eq!(r.median_dt_ns, 10_000_000);
        assert!((r.hz() - 100.0).abs() < 1e-9);
        assert_eq!(r.gaps, 1);
        assert_eq!(r.max_dt_ns, 60_000_000);
        assert_eq!(r.min_dt_ns, 9_700_000);
    }

    #[test]
    fn needs_two_increasing_stamps() {
        assert!(SampleRate::detect(&[5]).is_none());
        assert!(SampleRate::detect(&[5, 5]).is_none());
        assert!(SampleRate::detect(&[5, 4]).is_none());
    }
}
