//! The publisher's schedule: one sample per period on an absolute time grid, without bursts.

/// Slots every `period_ns` from a start time. After a stall (the publisher woke a whole period
/// or more late) the missed slots are skipped and counted, not published in a burst: the
/// benchmark measures the pipeline, and a burst of catch-up samples would measure how deep the
/// queues are instead. Each sample carries the time it was really published as its stamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pacer {
    period_ns: u64,
    due_ns: u64,
    skipped: u64,
    max_late_ns: u64,
}

impl Pacer {
    /// The first slot at `start_ns`; `period_ns` of at least 1.
    pub fn new(start_ns: u64, period_ns: u64) -> Pacer {
        Pacer {
            period_ns: period_ns.max(1),
            due_ns: start_ns,
            skipped: 0,
            max_late_ns: 0,
        }
    }

    /// When the next sample is due (CLOCK_MONOTONIC ns).
    pub fn due_ns(&self) -> u64 {
        self.due_ns
    }

    /// A sample was published at `now_ns`: the next slot is one period after this one, or,
    /// `now_ns` being a period or more late, the first slot after `now_ns` (the slots between
    /// are skipped).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn published(&mut self, now_ns: u64) {
        let late = now_ns.saturating_sub(self.due_ns);
        self.max_late_ns = self.max_late_ns.max(late);
        let missed = late / self.period_ns;
        self.skipped += missed;
        self.due_ns += (missed + 1) * self.period_ns;
    }

    /// Slots skipped after stalls so far.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The latest a sample was published after its slot (ns).
    pub fn max_late_ns(&self) -> u64 {
        self.max_late_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_samples_follow_the_grid() {
        let mut p = Pacer::new(1000, 100);
        p.published(1000);
        assert_eq!(p.due_ns(), 1100);
        p.published(1150);
        assert_eq!(p.due_ns(), 1200, "late by half a period: the grid is kept");
        assert_eq!(p.skipped(), 0);
        assert_eq!(p.max_late_ns(), 50);
    }

    #[test]
    fn a_stall_skips_the_missed_slots_instead_of_bursting() {
        let mut p = Pacer::new(0, 100);
        p.published(0);
        p.published(1050); // due at 100: 950 late, slots 200..=1000 missed
        assert_eq!(p.skipped(), 9);
        assert_eq!(p.due_ns(), 1100);
    }
}
