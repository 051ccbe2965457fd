//! The supervisor's own view, read from its status messages: per-stage tick times
//! (`SupervisorStatus::stage_ns`), the tick time, and its counters at the start and the end.

use hdrhistogram::Histogram;
use tipguard_wire::{STAGES, SupervisorStatus};

use crate::stats::new_histogram;

/// Statuses gathered over a run. The supervisor publishes one status per tick (and one per
/// heartbeat, repeating the last tick's figures); a status counts for the stage histograms only
/// when its tick count advanced, so each tick is counted once. A monitor that falls behind loses
/// statuses (safe overflow), so the histograms sample the ticks; [`StageStats::ticks_seen`] says
/// how many.
#[derive(Debug, Clone)]
pub struct StageStats {
    /// Per-stage time of each tick seen (ns), in `STAGE_NAMES` order.
    pub stage: [Histogram<u64>; STAGES],
    /// Receive-to-command-published time of each tick seen (ns).
    pub tick: Histogram<u64>,
    /// Ticks whose status was seen.
    pub ticks_seen: u64,
    /// Statuses received (ticks and heartbeats).
    pub statuses: u64,
    /// The first status of a tick (its `heap_allocs` include the connection set-up).
    pub first_tick: Option<SupervisorStatus>,
    /// The status with the most ticks.
    pub last: Option<SupervisorStatus>,
}

impl Default for StageStats {
    fn default() -> Self {
        StageStats {
            stage: core::array::from_fn(|_| new_histogram()),
            tick: new_histogram(),
            ticks_seen: 0,
            statuses: 0,
            first_tick: None,
            last: None,
        }
    }
}

impl StageStats {
    /// Takes in one status.
    pub fn push(&mut self, status: &SupervisorStatus) {
        self.statuses += 1;
        let previous = self.last.map_or(0, |s| s.ticks);
        if self.last.is_none() || status.ticks >= previous {
            self.last = Some(*status);
        }
        if status.ticks == 0 || status.ticks <= previous {
            return;
        }
        if self.first_tick.is_none() {
            self.first_tick = Some(*status);
        }
        self.ticks_seen += 1;
        for (h, &ns) in self.stage.iter_mut().zip(&status.stage_ns) {
            h.saturating_record(u64::from(ns).max(1));
        }
        self.tick
            .saturating_record(u64::from(status.tick_ns).max(1));
    }

    /// Heap allocations on the tick thread from the first tick seen to the last status: the
    /// steady-state loop (the connection set-up before it excluded). `None` without ticks.
    pub fn loop_heap_allocs(&self) -> Option<u64> {
        let (first, last) = (self.first_tick?, self.last?);
        Some(last.heap_allocs.saturating_sub(first.heap_allocs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(ticks: u64, heap: u64, stage: u32) -> SupervisorStatus {
        SupervisorStatus {
            ticks,
            heap_allocs: heap,
            stage_ns: [stage; STAGES],
            tick_ns: 5 * stage,
            ..SupervisorStatus::default()
        }
    }

    #[test]
    fn each_tick_counts_once_and_heartbeats_do_not() {
        let mut s = StageStats::default();
        s.push(&status(0, 7, 0)); // awaiting input
        s.push(&status(1, 9, 100));
        s.push(&status(1, 9, 100)); // heartbeat repeats the tick
        s.push(&status(3, 9, 300));
        assert_eq!((s.statuses, s.ticks_seen), (4, 2));
        assert_eq!(s.stage[2].len(), 2);
        assert_eq!(s.first_tick.unwrap().ticks, 1);
        assert_eq!(s.last.unwrap().ticks, 3);
        assert_eq!(s.loop_heap_allocs(), Some(0));
    }
}
