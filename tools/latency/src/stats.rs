//! End-to-end latencies from the publisher's stamps and the controller's receipts.

use hdrhistogram::Histogram;

/// Largest latency the histograms hold (ns): 100 s; longer ones are clamped there.
pub const MAX_TRACKED_NS: u64 = 100_000_000_000;
/// Significant decimal digits of the histograms (0.1 % resolution).
pub const SIGNIFICANT_DIGITS: u8 = 3;

/// The quantiles reported, in the table's order.
pub const QUANTILES: [(&str, f64); 4] =
    [("p50", 0.5), ("p90", 0.9), ("p99", 0.99), ("p99.9", 0.999)];

/// A histogram of nanoseconds over [`MAX_TRACKED_NS`] at [`SIGNIFICANT_DIGITS`].
pub fn new_histogram() -> Histogram<u64> {
    // Bounds and precision are constants within HdrHistogram's limits.
    Histogram::new_with_bounds(1, MAX_TRACKED_NS, SIGNIFICANT_DIGITS)
        .expect("constant histogram bounds are valid")
}

/// Latencies of one run: every published sample's command receipt minus its stamp.
#[derive(Debug, Clone)]
pub struct Latencies {
    /// Latency of every sample whose command arrived (ns).
    pub histogram: Histogram<u64>,
    /// Samples published.
    pub published: u64,
    /// Samples whose command arrived.
    pub received: u64,
    /// Samples whose command never arrived (dropped from a queue, or the process fell behind).
    pub lost: u64,
    /// Samples whose command arrived later than [`Latencies::late_after_ns`].
    pub late: u64,
    /// The lateness bound (ns): one sample period (the command came after the next sample was
    /// due).
    pub late_after_ns: u64,
    /// Receipts before their stamp (impossible on one clock; counted, not recorded).
    pub before_stamp: u64,
}

impl Latencies {
    /// Joins `stamps_ns[i]` (sample `i` published) with `receipts_ns[i]` (its command received,
    /// 0 for none). Receipts beyond the stamps are ignored; missing receipts count as lost.
    pub fn from_stamps(stamps_ns: &[u64], receipts_ns: &[u64], late_after_ns: u64) -> Latencies {
        let mut out = Latencies {
            histogram: new_histogram(),
            published: stamps_ns.len() as u64,
            received: 0,
            lost: 0,
            late: 0,
            late_after_ns,
            before_stamp: 0,
        };
        for (i, &stamp) in stamps_ns.iter().enumerate() {
            let receipt = receipts_ns.get(i).copied().unwrap_or(0);
            if receipt == 0 {
                out.lost += 1;
                continue;
            }
            let Some(latency) = receipt.checked_sub(stamp) else {
                out.before_stamp += 1;
                continue;
            };
            out.received += 1;
            if latency > late_after_ns {
                out.late += 1;
            }
            out.histogram.saturating_record(latency.max(1));
        }
        out
    }

    /// The latency at `quantile` (ns), `None` without any receipt.
    pub fn quantile_ns(&self, quantile: f64) -> Option<u64> {
        (!self.histogram.is_empty()).then(|| self.histogram.value_at_quantile(quantile))
    }

    /// The largest latency (ns), `None` without any receipt.
    pub fn max_ns(&self) -> Option<u64> {
        (!self.histogram.is_empty()).then(|| self.histogram.max())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_and_receipts_make_latencies_and_losses() {
        let stamps = [1_000, 2_000, 3_000, 4_000];
        let receipts = [1_005, 0, 3_500, 4_010];
        let l = Latencies::from_stamps(&stamps, &receipts, 100);
        assert_eq!((l.published, l.received, l.lost, l.late), (4, 3, 1, 1));
        assert_eq!(l.quantile_ns(0.0), Some(5));
        assert_eq!(l.max_ns(), Some(500));
        assert_eq!(l.histogram.len(), 3);
    }

    #[test]
    fn a_run_without_receipts_has_no_percentiles() {
        let l = Latencies::from_stamps(&[1, 2], &[], 10);
        assert_eq!((l.lost, l.quantile_ns(0.5)), (2, None));
    }
}
