//! The first check of every raw IMU sample, before it reaches the forecaster.

use serde::{Deserialize, Serialize};

use crate::config::ms_to_ns;
use crate::{AXES, Cause, ImuSample, Level, SampleGuardConfig};

/// What the guard decided about one sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SampleVerdict {
    /// Feed the sample to the forecaster, the scorer and the tilt guard. Rejected samples
    /// (non-finite, time going back, duplicates) are fed to nothing.
    pub accepted: bool,
    /// The forecaster window and the residual scorer must be cleared (before this sample is
    /// pushed, if accepted): on the first sample, a gap, a sequence restart, a rejected
    /// non-finite sample, and the first accepted sample after one.
    pub reset_window: bool,
    /// Sample-guard flags raised by this sample (bits of [`Cause::SAMPLE_FAULT_MASK`]).
    pub faults: Cause,
    /// The most severe configured level of the raised flags.
    pub level: Level,
    /// Axes (bit `i` = axis `i`) stuck for the fault count or more.
    pub stuck_axes: u8,
    /// Axes (bit `i` = axis `i`) at the sensor's range.
    pub saturated_axes: u8,
}

/// Judges each raw sample: non-finite values, time order, sequence and time gaps, saturation and
/// stuck axes. Stale input (no sample at all) is judged by [`crate::Policy::check_deadline`],
/// because no sample means no call here.
///
/// - NaN or Inf on any axis: rejected, `NON_FINITE`, and the window must be reset; after
///   `non_finite_fault_count` in a row, `non_finite_level`.
/// - A stamp not after the previous accepted or rejected one, or a repeated sequence number:
///   rejected, `TIME_ORDER` at `time_order_level`; the window stays valid (the sample is dropped).
///   After `resync_after` such samples in a row that are consistent among themselves (each one's
///   sequence number +1 and stamp later than the one before), the guard takes them as the new
///   truth (a clock that jumped, a corrupted stamp, a driver restart with its own clock): that
///   sample is accepted as a restart with `TIME_ORDER | SEQUENCE_GAP` and a window reset.
///   Until then no sample is accepted, so the stale deadline has usually stopped the rover.
/// - A stamp further ahead of the previous accepted one than the host time elapsed between
///   their receive times plus the stale deadline: rejected the same way, `STAMP_AHEAD` at
///   `time_order_level` (with the same resync rule). The stamp never becomes the clock: the
///   policy's holds and stale deadline run on the host's receive times.
/// - A sequence number that skips, a stamp interval over `max_interval_ms`, or a sequence number
///   that goes back while time goes forward (a driver restart): accepted, `SEQUENCE_GAP` at
///   `sequence_gap_level`, and the window must be reset.
/// - `|value| >= saturation_fraction * range`: accepted, `SATURATED` at `saturated_level`.
/// - The same value on one axis `stuck_fault_count` samples in a row: accepted, `STUCK_AXIS` at
///   `stuck_level`, until the axis changes.
#[derive(Debug, Clone)]
pub struct SampleGuard {
    max_interval_ns: u64,
    saturation_limit: [f32; AXES],
    non_finite_fault_count: u32,
    stuck_fault_count: u32,
    non_finite_level: Level,
    stuck_level: Level,
    saturated_level: Level,
    sequence_gap_level: Level,
    time_order_level: Level,
    /// How far a stamp may run ahead of the host time elapsed since the previous sample (ns):
    /// the stale deadline.
    stamp_slack_ns: u64,
    resync_after: u32,
    /// Consecutive time-order rejections that are consistent among themselves.
    rejected_run: u32,
    /// Sequence number and stamp of the last time-order rejection.
    last_rejected: Option<(u64, u64)>,
    /// Sequence number and stamp of the last sample that passed the time-order check.
    last: Option<(u64, u64)>,
    /// Host receive time of that sample (ns).
    last_received_ns: u64,
    last_values: [f32; AXES],
    repeats: [u32; AXES],
    non_finite_run: u32,
    /// The next accepted sample starts a new window (start, or after a rejected sample).
    window_broken: bool,
}

impl SampleGuard {
    /// A guard from a validated configuration.
    pub fn new(config: &SampleGuardConfig) -> SampleGuard {
        let accel = (config.accel_range_mps2 * config.saturation_fraction) as f32;
        let gyro = (config.gyro_range_radps * config.saturation_fraction) as f32;
        SampleGuard {
            max_interval_ns: ms_to_ns(config.max_interval_ms),
            saturation_limit: [accel, accel, accel, gyro, gyro, gyro],
            non_finite_fault_count: config.non_finite_fault_count,
            stuck_fault_count: config.stuck_fault_count,
            non_finite_level: config.non_finite_level,
            stuck_level: config.stuck_level,
            saturated_level: config.saturated_level,
            sequence_gap_level: config.sequence_gap_level,
            time_order_level: config.time_order_level,
            stamp_slack_ns: ms_to_ns(config.stale_after_ms),
            resync_after: config.resync_after,
            rejected_run: 0,
            last_rejected: None,
            last: None,
            last_received_ns: 0,
            last_values: [f32::NAN; AXES],
            repeats: [0; AXES],
            non_finite_run: 0,
            window_broken: true,
        }
    }

    /// Non-finite samples in a row so far.
    pub fn non_finite_run(&self) -> u32 {
        self.non_finite_run
    }

    /// Judge one raw sample, received at `received_ns` on the host's monotonic clock (the
    /// clock its stamp is checked against; never going back).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn check(&mut self, reading: &ImuSample, received_ns: u64) -> SampleVerdict {
        let mut verdict = SampleVerdict::default();

        let mut resynced = false;
        let out_of_order = self.last.and_then(|(last_seq, last_stamp)| {
            let host_elapsed = received_ns.saturating_sub(self.last_received_ns);
            if reading.stamp_ns <= last_stamp || reading.seq == last_seq {
                Some(Cause::TIME_ORDER)
            } else if reading.stamp_ns - last_stamp
                > host_elapsed.saturating_add(self.stamp_slack_ns)
            {
                Some(Cause::STAMP_AHEAD)
            } else {
                None
            }
        });
        if let Some(fault) = out_of_order {
            let consistent = self.last_rejected.is_some_and(|(seq, stamp)| {
                reading.seq == seq.wrapping_add(1) && reading.stamp_ns > stamp
            });
            self.rejected_run = if consistent {
                self.rejected_run.saturating_add(1)
            } else {
                1
            };
            self.last_rejected = Some((reading.seq, reading.stamp_ns));
            verdict.faults = fault;
            verdict.level = self.time_order_level;
            if self.rejected_run < self.resync_after {
                return verdict;
            }
            resynced = true;
        }
        self.rejected_run = 0;
        self.last_rejected = None;
        let previous = self.last.replace((reading.seq, reading.stamp_ns));
        self.last_received_ns = received_ns;

        if reading.values.iter().any(|v| !v.is_finite()) {
            self.non_finite_run = self.non_finite_run.saturating_add(1);
            self.window_broken = true;
            verdict.reset_window = true;
            verdict.faults |= Cause::NON_FINITE;
            if self.non_finite_run >= self.non_finite_fault_count {
                verdict.level = verdict.level.max(self.non_finite_level);
            }
            return verdict;
        }
        self.non_finite_run = 0;
        verdict.accepted = true;

        if let Some((last_seq, last_stamp)) = previous {
            let seq_gap = reading.seq != last_seq.wrapping_add(1);
            let time_gap = reading.stamp_ns.saturating_sub(last_stamp) > self.max_interval_ns;
            if resynced || seq_gap || time_gap {
                verdict.faults |= Cause::SEQUENCE_GAP;
                verdict.level = verdict.level.max(self.sequence_gap_level);
                self.window_broken = true;
            }
        }
        verdict.reset_window = self.window_broken;
        self.window_broken = false;

        for axis in 0..AXES {
            let value = reading.values[axis];
            if value.abs() >= self.saturation_limit[axis] {
                verdict.saturated_axes |= 1 << axis;
            }
            if value == self.last_values[axis] {
                self.repeats[axis] = self.repeats[axis].saturating_add(1);
            } else {
                self.repeats[axis] = 1;
                self.last_values[axis] = value;
            }
            if self.repeats[axis] >= self.stuck_fault_count {
                verdict.stuck_axes |= 1 << axis;
            }
        }
        if verdict.saturated_axes != 0 {
            verdict.faults |= Cause::SATURATED;
            verdict.level = verdict.level.max(self.saturated_level);
        }
        if verdict.stuck_axes != 0 {
            verdict.faults |= Cause::STUCK_AXIS;
            verdict.level = verdict.level.max(self.stuck_level);
        }
        verdict
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD_NS: u64 = 10_000_000;

    /// Samples received at their own stamps (a driver on the host's clock, as offline).
    trait AtStamp {
        fn check_at_stamp(&mut self, reading: &ImuSample) -> SampleVerdict;
    }

    impl AtStamp for SampleGuard {
        fn check_at_stamp(&mut self, reading: &ImuSample) -> SampleVerdict {
            self.check(reading, reading.stamp_ns)
        }
    }

    fn guard() -> SampleGuard {
        SampleGuard::new(&SampleGuardConfig::default())
    }

    /// A plausible sample at rest with a little noise so it is never stuck.
    fn reading(seq: u64) -> ImuSample {
        let wobble = (seq % 7) as f32 * 1.0e-3;
        ImuSample {
            seq,
            stamp_ns: 1_000_000_000 + seq * PERIOD_NS,
            values: [
                0.01 + wobble,
                -0.02 + wobble,
                9.81 + wobble,
                wobble,
                -wobble,
                0.5 * wobble,
            ],
        }
    }

    #[test]
    fn clean_stream_is_accepted_and_first_sample_starts_the_window() {
        let mut g = guard();
        let first = g.check_at_stamp(&reading(0));
        assert!(first.accepted && first.reset_window);
        assert_eq!(first.faults, Cause::NONE);
        for seq in 1..200 {
            let v = g.check_at_stamp(&reading(seq));
            assert_eq!(
                v,
                SampleVerdict {
                    accepted: true,
                    ..SampleVerdict::default()
                },
                "seq {seq}"
            );
        }
    }

    #[test]
    fn non_finite_is_rejected_and_k_in_a_row_is_a_fault() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        for (seq, expect_level) in [
            (1, Level::Nominal),
            (2, Level::Nominal),
            (3, Level::EmergencyStop),
            (4, Level::EmergencyStop),
        ] {
            let mut r = reading(seq);
            r.values[seq as usize % AXES] = if seq % 2 == 0 {
                f32::NAN
            } else {
                f32::INFINITY
            };
            let v = g.check_at_stamp(&r);
            assert!(!v.accepted);
            assert!(v.reset_window);
            assert_eq!(v.faults, Cause::NON_FINITE);
            assert_eq!(v.level, expect_level, "seq {seq}");
        }
        // The next finite sample is accepted and the run ends. It starts the new window
        // (clearing an already cleared window again costs nothing and covers a supervisor that
        // only clears on accepted samples).
        let v = g.check_at_stamp(&reading(5));
        assert!(v.accepted);
        assert!(v.reset_window);
        assert_eq!(v.faults, Cause::NONE);
        assert_eq!(g.non_finite_run(), 0);
    }

    #[test]
    fn a_finite_sample_between_non_finite_ones_restarts_the_count() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        let nan = |seq| {
            let mut r = reading(seq);
            r.values[0] = f32::NAN;
            r
        };
        g.check_at_stamp(&nan(1));
        g.check_at_stamp(&nan(2));
        g.check_at_stamp(&reading(3));
        assert_eq!(g.check_at_stamp(&nan(4)).level, Level::Nominal);
    }

    #[test]
    fn time_going_back_or_a_duplicate_is_rejected_without_breaking_the_window() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        g.check_at_stamp(&reading(1));
        let duplicate = g.check_at_stamp(&reading(1));
        assert!(!duplicate.accepted && !duplicate.reset_window);
        assert_eq!(duplicate.faults, Cause::TIME_ORDER);
        assert_eq!(duplicate.level, Level::Warning);

        let mut back = reading(2);
        back.stamp_ns = reading(0).stamp_ns;
        assert_eq!(g.check_at_stamp(&back).faults, Cause::TIME_ORDER);

        let mut same_seq_later = reading(1);
        same_seq_later.stamp_ns += 1;
        assert_eq!(g.check_at_stamp(&same_seq_later).faults, Cause::TIME_ORDER);

        let next = g.check_at_stamp(&reading(2));
        assert!(next.accepted && !next.reset_window);
        assert_eq!(next.faults, Cause::NONE);
    }

    #[test]
    fn a_corrupted_future_stamp_is_survived_by_resynchronising() {
        let mut g = guard();
        for seq in 0..10 {
            g.check_at_stamp(&reading(seq));
        }
        let mut corrupt = reading(10);
        corrupt.stamp_ns += 3_600_000_000_000; // an hour ahead
        let v = g.check_at_stamp(&corrupt);
        assert!(v.accepted, "a time gap, accepted");
        // The honest stream continues behind it: rejected until ten agree with each other.
        for seq in 11..20 {
            let v = g.check_at_stamp(&reading(seq));
            assert!(!v.accepted, "seq {seq}");
            assert_eq!(v.faults, Cause::TIME_ORDER);
        }
        let v = g.check_at_stamp(&reading(20));
        assert!(v.accepted && v.reset_window);
        assert_eq!(v.faults, Cause::TIME_ORDER | Cause::SEQUENCE_GAP);
        let v = g.check_at_stamp(&reading(21));
        assert!(v.accepted && !v.reset_window && v.faults.is_empty());
    }

    #[test]
    fn repeated_duplicates_never_resynchronise() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        g.check_at_stamp(&reading(1));
        for _ in 0..100 {
            assert!(!g.check_at_stamp(&reading(1)).accepted);
            assert!(!g.check_at_stamp(&reading(0)).accepted);
        }
    }

    #[test]
    fn sequence_gap_is_accepted_and_resets_the_window() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        g.check_at_stamp(&reading(1));
        let v = g.check_at_stamp(&reading(3));
        assert!(v.accepted && v.reset_window);
        assert_eq!(v.faults, Cause::SEQUENCE_GAP);
        assert_eq!(v.level, Level::Warning);
        let v = g.check_at_stamp(&reading(4));
        assert!(!v.reset_window && v.faults.is_empty());
    }

    #[test]
    fn time_gap_with_contiguous_sequence_is_a_gap() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        let mut late = reading(1);
        late.stamp_ns += 20_000_000; // 30 ms after the previous sample, limit 25 ms
        let v = g.check_at_stamp(&late);
        assert!(v.accepted && v.reset_window);
        assert_eq!(v.faults, Cause::SEQUENCE_GAP);
    }

    #[test]
    fn sequence_restart_is_a_gap_not_a_rejection() {
        let mut g = guard();
        for seq in 100..105 {
            g.check_at_stamp(&reading(seq));
        }
        let mut restarted = reading(0);
        restarted.stamp_ns = reading(105).stamp_ns;
        let v = g.check_at_stamp(&restarted);
        assert!(v.accepted && v.reset_window);
        assert_eq!(v.faults, Cause::SEQUENCE_GAP);
    }

    #[test]
    fn saturation_is_flagged_per_axis() {
        let mut g = guard();
        g.check_at_stamp(&reading(0));
        let mut r = reading(1);
        r.values[1] = -156.9;
        r.values[5] = 34.9 * 0.995;
        let v = g.check_at_stamp(&r);
        assert!(v.accepted);
        assert_eq!(v.faults, Cause::SATURATED);
        assert_eq!(v.saturated_axes, 0b10_0010);
        assert_eq!(v.level, Level::SlowDown);
        let mut r = reading(2);
        r.values[0] = 150.0; // below 0.99 * 156.9 = 155.3
        assert_eq!(g.check_at_stamp(&r).saturated_axes, 0);
    }

    #[test]
    fn stuck_axis_is_a_fault_after_n_identical_values() {
        let config = SampleGuardConfig {
            stuck_fault_count: 5,
            ..SampleGuardConfig::default()
        };
        let mut g = SampleGuard::new(&config);
        for seq in 0..10u64 {
            let mut r = reading(seq);
            r.values[4] = 0.125;
            let v = g.check_at_stamp(&r);
            let expect_stuck = seq >= 4;
            assert_eq!(
                v.faults.contains(Cause::STUCK_AXIS),
                expect_stuck,
                "seq {seq}"
            );
            if expect_stuck {
                assert_eq!(v.stuck_axes, 1 << 4);
                assert_eq!(v.level, Level::EmergencyStop);
            }
        }
        let v = g.check_at_stamp(&reading(10));
        assert_eq!(v.stuck_axes, 0, "a changed value clears the fault");
    }

    #[test]
    fn levels_follow_the_configuration() {
        let config = SampleGuardConfig {
            sequence_gap_level: Level::SlowDown,
            saturated_level: Level::Nominal,
            ..SampleGuardConfig::default()
        };
        let mut g = SampleGuard::new(&config);
        g.check_at_stamp(&reading(0));
        let mut r = reading(2);
        r.values[0] = 200.0;
        let v = g.check_at_stamp(&r);
        assert_eq!(v.faults, Cause::SEQUENCE_GAP | Cause::SATURATED);
        assert_eq!(v.level, Level::SlowDown);
    }
}
