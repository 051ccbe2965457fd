//! The first check of every raw IMU sample, before it reaches the forecaster.

use serde::{Deserialize, Serialize};

use crate::checks::{MAX_DURATION_MS, MIN_DURATION_MS, MIN_POSITIVE, check_closed, check_count};
use crate::units::ms_to_ns;
use crate::{AXES, Cause, ConfigError, ImuSample, Level};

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
    /// The sample was older than the stale deadline when it was taken from the queue (a
    /// backlog after a stall): dropped unjudged, fed to nothing; the next judged sample is a
    /// gap. Not a fault of the sample: the policy is not stepped on it.
    #[serde(default)]
    pub stale: bool,
}

/// How fast the stream's delay floor rises with host time: 1 ns per `DELAY_FLOOR_LEAK` ns,
/// 1000 ppm. A sensor clock up to that much slower than the host's is tracked (its samples
/// never read as a growing backlog; crystals are within 100 ppm), and a real backlog of `D`
/// is underestimated by at most `D / 1000` (0.3 ms after a 300 ms stall).
const DELAY_FLOOR_LEAK: u64 = 1_000;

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
/// - A sample older than the stale deadline when received: dropped unjudged
///   ([`SampleVerdict::stale`]), counted ([`SampleGuard::stale_dropped`]), and the next judged
///   sample is a gap. Its age is its delay (receive time minus stamp) beyond the stream's delay
///   floor: the least delay seen, rising by at most 1000 ppm of host time, so the sensor's
///   clock need not be the host's. A resync restarts the floor.
/// - `|value| >= saturation_fraction * range`: accepted, `SATURATED` at `saturated_level`.
/// - The same value on one axis `stuck_fault_count` samples in a row: accepted, `STUCK_AXIS` at
///   `stuck_level`, until the axis changes.
#[derive(Debug, Clone)]
pub struct SampleGuard {
    max_interval_ns: u64,
    /// The rate check, once the expected rate is known ([`SampleGuard::expect_rate_hz`]).
    rate: Option<RateCheck>,
    rate_tolerance: f64,
    rate_window_ns: u64,
    rate_level: Level,
    saturation_limit: [f32; AXES],
    non_finite_fault_count: u32,
    stuck_fault_count: u32,
    non_finite_level: Level,
    stuck_level: Level,
    saturated_level: Level,
    sequence_gap_level: Level,
    time_order_level: Level,
    /// The stale deadline (ns): how far a stamp may run ahead of the host time elapsed since
    /// the previous sample, and how old a sample may be when received.
    stale_after_ns: u64,
    resync_after: u32,
    /// Consecutive time-order rejections that are consistent among themselves.
    rejected_run: u32,
    /// Sequence number and stamp of the last time-order rejection.
    last_rejected: Option<(u64, u64)>,
    /// Sequence number and stamp of the last sample that passed the time-order check.
    last: Option<(u64, u64)>,
    /// Host receive time of that sample (ns).
    last_received_ns: u64,
    /// The least delay (receive time - stamp, ns) seen, leaking up by `DELAY_FLOOR_LEAK`;
    /// i128 so any two u64 clocks subtract.
    delay_floor: Option<i128>,
    /// Samples dropped as older than the stale deadline since start.
    stale_dropped: u64,
    /// Of those, the ones since the last sample that passed the time-order check.
    stale_since_last: u64,
    /// Sequence numbers skipped at forward gaps, net of the stale drops between: samples
    /// never received (a queue that overflowed in a stall, a driver that skipped them).
    missing: u64,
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
            rate: None,
            rate_tolerance: config.rate_tolerance,
            rate_window_ns: ms_to_ns(config.rate_window_ms),
            rate_level: config.rate_level,
            saturation_limit: [accel, accel, accel, gyro, gyro, gyro],
            non_finite_fault_count: config.non_finite_fault_count,
            stuck_fault_count: config.stuck_fault_count,
            non_finite_level: config.non_finite_level,
            stuck_level: config.stuck_level,
            saturated_level: config.saturated_level,
            sequence_gap_level: config.sequence_gap_level,
            time_order_level: config.time_order_level,
            stale_after_ns: ms_to_ns(config.stale_after_ms),
            resync_after: config.resync_after,
            rejected_run: 0,
            last_rejected: None,
            last: None,
            last_received_ns: 0,
            delay_floor: None,
            stale_dropped: 0,
            stale_since_last: 0,
            missing: 0,
            last_values: [f32::NAN; AXES],
            repeats: [0; AXES],
            non_finite_run: 0,
            window_broken: true,
        }
    }

    /// Check the IMU's rate against `rate_hz` from here on (init: the model's rate, then the
    /// supervisor's `--imu-rate-hz`). Without it the rate is not checked.
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] for a rate that is not positive and finite; the guard is
    /// then unchanged.
    pub fn expect_rate_hz(&mut self, rate_hz: f64) -> Result<(), ConfigError> {
        check_rate(rate_hz)?;
        self.rate = Some(RateCheck {
            period_ns: 1.0e9 / rate_hz,
            anchor: None,
            fault: false,
        });
        Ok(())
    }

    /// Whether `max_interval_ms` follows from the IMU's rate (checked where a deployment's
    /// rate is given: the supervisor's start): at least [`MIN_INTERVAL_PERIODS`] periods
    /// (below, every sample on time would be a gap; 2.5, one lost sample, is the default's at
    /// 100 Hz), and at most the stale deadline (a longer gap is stale input anyway).
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] naming `sample_guard.max_interval_ms`, the rate and the
    /// range in ms (or `imu_rate_hz` for a rate that is not positive and finite).
    pub fn check_interval_for_rate(&self, rate_hz: f64) -> Result<(), ConfigError> {
        check_rate(rate_hz)?;
        let period_ms = 1.0e3 / rate_hz;
        let lo_ms = MIN_INTERVAL_PERIODS * period_ms;
        let hi_ms = self.stale_after_ns as f64 * 1.0e-6;
        let interval_ms = self.max_interval_ns as f64 * 1.0e-6;
        if !(lo_ms..=hi_ms.max(lo_ms)).contains(&interval_ms) {
            return Err(ConfigError::OutOfRange {
                key: "sample_guard.max_interval_ms".to_owned(),
                value: interval_ms,
                allowed: format!(
                    "{MIN_INTERVAL_PERIODS} periods of the IMU at {rate_hz} Hz ({lo_ms:.3} ms) \
                     to the stale deadline ({hi_ms:.3} ms); 2.5 periods, {:.3} ms, flags one \
                     lost sample",
                    2.5 * period_ms
                ),
            });
        }
        Ok(())
    }

    /// The rate being checked against (Hz), if any.
    pub fn expected_rate_hz(&self) -> Option<f64> {
        self.rate.as_ref().map(|r| 1.0e9 / r.period_ns)
    }

    /// Non-finite samples in a row so far.
    pub fn non_finite_run(&self) -> u32 {
        self.non_finite_run
    }

    /// Samples dropped unjudged since start as older than the stale deadline.
    pub fn stale_dropped(&self) -> u64 {
        self.stale_dropped
    }

    /// Sequence numbers skipped at forward gaps since start, net of the stale drops: samples
    /// the supervisor never received. A forged or restarted sequence that jumps ahead counts
    /// its whole jump.
    pub fn missing(&self) -> u64 {
        self.missing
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
                > host_elapsed.saturating_add(self.stale_after_ns)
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

        let delay = i128::from(received_ns) - i128::from(reading.stamp_ns);
        let floor = match self.delay_floor {
            Some(floor) if !resynced => {
                let leak = received_ns.saturating_sub(self.last_received_ns) / DELAY_FLOOR_LEAK;
                delay.min(floor + i128::from(leak))
            }
            _ => delay,
        };
        if delay - floor > i128::from(self.stale_after_ns) {
            self.stale_dropped = self.stale_dropped.saturating_add(1);
            self.stale_since_last = self.stale_since_last.saturating_add(1);
            self.window_broken = true;
            verdict.stale = true;
            return verdict;
        }
        self.delay_floor = Some(floor);
        let stale_between = std::mem::take(&mut self.stale_since_last);
        let previous = self.last.replace((reading.seq, reading.stamp_ns));
        self.last_received_ns = received_ns;
        if let Some((last_seq, _)) = previous
            && reading.seq > last_seq
            && !resynced
        {
            let skipped = reading.seq - last_seq - 1;
            self.missing = self
                .missing
                .saturating_add(skipped.saturating_sub(stale_between));
        }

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

        let mut gap = resynced;
        if let Some((last_seq, last_stamp)) = previous {
            let seq_gap = reading.seq != last_seq.wrapping_add(1);
            let time_gap = reading.stamp_ns.saturating_sub(last_stamp) > self.max_interval_ns;
            gap |= seq_gap || time_gap;
            if gap {
                verdict.faults |= Cause::SEQUENCE_GAP;
                verdict.level = verdict.level.max(self.sequence_gap_level);
                self.window_broken = true;
            }
        }
        // A gap (lost samples, a stall with contiguous numbers) starts a new rate window: a
        // window measures only a stream without gaps.
        if let Some(rate) = &mut self.rate
            && rate.measure(reading, gap, self.rate_window_ns, self.rate_tolerance)
        {
            verdict.faults |= Cause::IMU_RATE;
            verdict.level = verdict.level.max(self.rate_level);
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

fn check_rate(rate_hz: f64) -> Result<(), ConfigError> {
    if rate_hz.is_finite() && rate_hz > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            key: "imu_rate_hz".to_owned(),
            value: rate_hz,
            allowed: "a positive, finite rate in Hz".to_owned(),
        })
    }
}

/// The least `sample_guard.max_interval_ms` in periods of the IMU's rate: from 1.5 a sample
/// on time (give or take half a period of jitter) is never a gap.
pub const MIN_INTERVAL_PERIODS: f64 = 1.5;

/// The IMU's rate measured from its stamps: the mean period over a window of about
/// `rate_window_ms` without a gap, from the sequence numbers and stamps at the window's two
/// ends (a FIFO's bursts, delivered late with the sensor's stamps, do not bias it; a gap
/// starts a new window).
#[derive(Debug, Clone)]
struct RateCheck {
    /// The expected period (ns).
    period_ns: f64,
    /// Sequence number and stamp where the current window began.
    anchor: Option<(u64, u64)>,
    /// The last window was off the rate.
    fault: bool,
}

impl RateCheck {
    /// Takes an accepted sample; whether the rate is faulted (from the end of a window off
    /// the rate to the end of one within it). A gap (lost samples, a time gap, a resync)
    /// starts a new window and keeps the fault as it was.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    fn measure(&mut self, reading: &ImuSample, gap: bool, window_ns: u64, tolerance: f64) -> bool {
        match self.anchor {
            Some((seq, stamp)) if !gap && reading.seq > seq && reading.stamp_ns > stamp => {
                let span_ns = reading.stamp_ns - stamp;
                if span_ns >= window_ns {
                    let measured_ns = span_ns as f64 / (reading.seq - seq) as f64;
                    self.fault = (measured_ns / self.period_ns - 1.0).abs() > tolerance;
                    self.anchor = Some((reading.seq, reading.stamp_ns));
                }
            }
            _ => self.anchor = Some((reading.seq, reading.stamp_ns)),
        }
        self.fault
    }
}

/// `[sample_guard]`: what a sample must be to be fed to the detector, and how faults map to
/// levels. Stale input is always an [`Level::EmergencyStop`]; whether it latches is
/// `stale_latches`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleGuardConfig {
    /// No accepted sample for this long (ms, by the supervisor's clock) is stale input,
    /// whoever stalled (the driver, or the supervisor itself).
    pub stale_after_ms: f64,
    /// Whether a stale-input stop latches (an operator reset releases it). False: a protective
    /// stop, held until a clean window of accepted samples has followed the gap, then
    /// SlowDown and the holds.
    pub stale_latches: bool,
    /// Sensor stamps further apart than this (ms) are a gap even with contiguous sequence numbers.
    pub max_interval_ms: f64,
    /// The measured rate may be off the configured one by this fraction (dimensionless).
    pub rate_tolerance: f64,
    /// The rate is measured from the stamps over windows of this length (ms).
    pub rate_window_ms: f64,
    /// Level of a rate off the configured one (`IMU_RATE`).
    pub rate_level: Level,
    /// Accelerometer full-scale range (m/s^2, symmetric).
    pub accel_range_mps2: f64,
    /// Gyroscope full-scale range (rad/s, symmetric).
    pub gyro_range_radps: f64,
    /// A value at or beyond this fraction of full scale is saturated (dimensionless).
    pub saturation_fraction: f64,
    /// Non-finite samples in a row that make a fault (samples).
    pub non_finite_fault_count: u32,
    /// Level of the non-finite fault.
    pub non_finite_level: Level,
    /// Identical consecutive values on one axis that make it stuck (samples).
    pub stuck_fault_count: u32,
    /// Level of a stuck axis.
    pub stuck_level: Level,
    /// Level of a saturated sample.
    pub saturated_level: Level,
    /// Level of a sequence gap (the window refill adds `detector.refill_level`).
    pub sequence_gap_level: Level,
    /// Level of a sample rejected for going back in time or duplicating one.
    pub time_order_level: Level,
    /// Time-order rejections in a row, consistent among themselves, after which the guard
    /// resynchronises to them (samples).
    pub resync_after: u32,
}

impl Default for SampleGuardConfig {
    fn default() -> SampleGuardConfig {
        SampleGuardConfig {
            stale_after_ms: 50.0,
            stale_latches: false,
            max_interval_ms: 25.0,
            rate_tolerance: 0.1,
            rate_window_ms: 1000.0,
            rate_level: Level::EmergencyStop,
            accel_range_mps2: 156.9,
            gyro_range_radps: 34.9,
            saturation_fraction: 0.99,
            non_finite_fault_count: 3,
            non_finite_level: Level::EmergencyStop,
            stuck_fault_count: 100,
            stuck_level: Level::EmergencyStop,
            saturated_level: Level::SlowDown,
            sequence_gap_level: Level::Warning,
            time_order_level: Level::Warning,
            resync_after: 10,
        }
    }
}

impl SampleGuardConfig {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        check_closed(
            "sample_guard.stale_after_ms",
            self.stale_after_ms,
            MIN_DURATION_MS,
            MAX_DURATION_MS,
        )?;
        check_closed(
            "sample_guard.max_interval_ms",
            self.max_interval_ms,
            MIN_DURATION_MS,
            MAX_DURATION_MS,
        )?;
        check_closed(
            "sample_guard.rate_tolerance",
            self.rate_tolerance,
            0.01,
            1.0,
        )?;
        check_closed(
            "sample_guard.rate_window_ms",
            self.rate_window_ms,
            100.0,
            60_000.0,
        )?;
        check_closed(
            "sample_guard.accel_range_mps2",
            self.accel_range_mps2,
            MIN_POSITIVE,
            1.0e5,
        )?;
        check_closed(
            "sample_guard.gyro_range_radps",
            self.gyro_range_radps,
            MIN_POSITIVE,
            1.0e4,
        )?;
        check_closed(
            "sample_guard.saturation_fraction",
            self.saturation_fraction,
            MIN_POSITIVE,
            1.0,
        )?;
        check_count(
            "sample_guard.non_finite_fault_count",
            self.non_finite_fault_count,
            1,
            1_000_000,
        )?;
        check_count("sample_guard.resync_after", self.resync_after, 2, 1_000_000)?;
        check_count(
            "sample_guard.stuck_fault_count",
            self.stuck_fault_count,
            2,
            1_000_000,
        )?;
        Ok(())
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

    /// A stream at `period_ns` from seq 0, checked against 100 Hz; the verdicts.
    fn at_period(g: &mut SampleGuard, period_ns: u64, n: u64) -> Vec<SampleVerdict> {
        (0..n)
            .map(|seq| {
                let mut r = reading(seq);
                r.stamp_ns = 1_000_000_000 + seq * period_ns;
                g.check_at_stamp(&r)
            })
            .collect()
    }

    fn rate_guard() -> SampleGuard {
        let mut g = guard();
        g.expect_rate_hz(100.0).unwrap();
        g
    }

    #[test]
    fn max_interval_ms_must_follow_from_the_rate() {
        // 25 ms: 2.5 periods at 100 Hz, 10 at 400 Hz (within the 50 ms stale deadline), 1.25
        // at 50 Hz (every sample a gap).
        assert!(guard().check_interval_for_rate(100.0).is_ok());
        assert!(guard().check_interval_for_rate(400.0).is_ok());
        let config = SampleGuardConfig {
            max_interval_ms: 60.0,
            ..SampleGuardConfig::default()
        };
        assert!(
            SampleGuard::new(&config)
                .check_interval_for_rate(100.0)
                .is_err(),
            "past the deadline"
        );
        for rate in [50.0, 30.0] {
            let text = guard()
                .check_interval_for_rate(rate)
                .unwrap_err()
                .to_string();
            assert!(text.contains("sample_guard.max_interval_ms"), "{text}");
            assert!(text.contains(&format!("{rate} Hz")), "{text}");
        }
        for rate in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(guard().check_interval_for_rate(rate).is_err(), "{rate}");
            let mut g = guard();
            assert!(g.expect_rate_hz(rate).is_err(), "{rate}");
            assert_eq!(g.expected_rate_hz(), None, "unchanged");
        }
    }

    /// Red team (issue 30, finding 3): a driver at 50 Hz (or 200 Hz) with honest stamps passed
    /// against a configured 100 Hz. The rate measured from the stamps over about a second, more
    /// than 10 % off, is `IMU_RATE` at `rate_level` (EmergencyStop by default).
    #[test]
    fn an_imu_at_another_rate_is_a_fault_after_about_a_second() {
        for (period_ms, first_fault) in [(20u64, 50usize), (5, 200), (12, 84)] {
            let verdicts = at_period(&mut rate_guard(), period_ms * 1_000_000, 400);
            let fault = verdicts
                .iter()
                .position(|v| v.faults.contains(Cause::IMU_RATE))
                .unwrap_or_else(|| panic!("{period_ms} ms: never faulted"));
            // The first window closes at the first sample 1 s after the first one.
            assert_eq!(fault, first_fault, "{period_ms} ms");
            assert_eq!(verdicts[fault].level, Level::EmergencyStop);
            assert!(
                verdicts[fault].accepted,
                "the sample itself is not rejected"
            );
            // And it stays faulted while the rate stays wrong.
            assert!(
                verdicts[fault..]
                    .iter()
                    .all(|v| v.faults.contains(Cause::IMU_RATE))
            );
        }
    }

    #[test]
    fn the_rate_within_its_tolerance_passes_whatever_is_lost_or_bunched() {
        // 100 Hz, 95 Hz and 109 Hz (within 10 %), and a long run.
        for period_ns in [10_000_000, 10_526_316, 9_174_312] {
            let verdicts = at_period(&mut rate_guard(), period_ns, 1000);
            assert!(
                verdicts.iter().all(|v| !v.faults.contains(Cause::IMU_RATE)),
                "period {period_ns} ns"
            );
        }
        // A stall with contiguous numbers (a driver stopped 150 ms, its next sample stamped
        // when it resumes), and lost samples: each gap starts a new window, so neither is
        // taken for a slow rate.
        for stall_at in [50u64, 150, 250] {
            let mut g = rate_guard();
            for seq in 0..600u64 {
                let mut r = reading(seq);
                if seq >= stall_at {
                    r.stamp_ns += 150_000_000;
                }
                let v = g.check_at_stamp(&r);
                assert!(
                    !v.faults.contains(Cause::IMU_RATE),
                    "stall at {stall_at}: seq {seq}"
                );
            }
        }
        let mut g = rate_guard();
        for seq in (0..600).filter(|seq| seq % 7 != 3) {
            let v = g.check_at_stamp(&reading(seq));
            assert!(!v.faults.contains(Cause::IMU_RATE), "seq {seq}");
        }
        // A FIFO's bursts: received late and in a bunch, but with the sensor's stamps.
        let mut g = rate_guard();
        for seq in 0..600u64 {
            let r = reading(seq);
            let received = r.stamp_ns + (seq % 10) * 1_000_000 + 30_000_000;
            let received = received - received % 40_000_000;
            let v = g.check(&r, received.max(r.stamp_ns));
            assert!(!v.faults.contains(Cause::IMU_RATE), "seq {seq}");
        }
    }

    #[test]
    fn a_rate_fault_clears_after_a_window_at_the_rate_and_is_unchecked_without_a_rate() {
        let mut g = rate_guard();
        let mut stamp = 1_000_000_000;
        let mut faulted_at = None;
        let mut cleared_at = None;
        for seq in 0..400u64 {
            // 50 Hz for 2 s, then 100 Hz.
            stamp += if seq < 100 { 20_000_000 } else { 10_000_000 };
            let mut r = reading(seq);
            r.stamp_ns = stamp;
            let v = g.check_at_stamp(&r);
            let faulted = v.faults.contains(Cause::IMU_RATE);
            if faulted && faulted_at.is_none() {
                faulted_at = Some(seq);
            }
            if !faulted && faulted_at.is_some() && cleared_at.is_none() {
                cleared_at = Some(seq);
            }
        }
        assert_eq!(faulted_at, Some(50));
        // Windows close at samples 50 and 101 (1 s of stamps each, both mostly 50 Hz); the
        // one from 101, wholly at 100 Hz, closes at 201 and clears it.
        assert_eq!(cleared_at, Some(201));
        // Without a configured rate nothing is measured.
        let verdicts = at_period(&mut guard(), 20_000_000, 400);
        assert!(verdicts.iter().all(|v| !v.faults.contains(Cause::IMU_RATE)));
        assert_eq!(guard().expected_rate_hz(), None);
        assert_eq!(rate_guard().expected_rate_hz(), Some(100.0));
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

    const MS: u64 = 1_000_000;

    /// Sample `seq` received `delay_ns` after its stamp.
    fn check_late(g: &mut SampleGuard, seq: u64, delay_ns: u64) -> SampleVerdict {
        let r = reading(seq);
        g.check(&r, r.stamp_ns + delay_ns)
    }

    #[test]
    fn a_backlog_older_than_the_stale_deadline_is_dropped_and_the_next_judged_is_a_gap() {
        let mut g = guard();
        // A driver on another clock: every sample arrives 3 ms after its stamp.
        for seq in 0..50 {
            assert!(check_late(&mut g, seq, 3 * MS).accepted);
        }
        // A 200 ms stall: samples 50..70 (200 ms of stamps) are taken at once at the end.
        let taken_at = reading(70).stamp_ns + 3 * MS;
        let mut stale = Vec::new();
        for seq in 50..70 {
            let v = g.check(&reading(seq), taken_at);
            if v.stale {
                assert!(!v.accepted && !v.reset_window && v.faults == Cause::NONE);
                stale.push(seq);
            } else {
                assert!(v.accepted, "seq {seq}");
            }
        }
        // 50 ms deadline at 10 ms a sample: 64 is 60 ms old (dropped), 65 is 50 ms (judged).
        assert_eq!(stale, (50..65).collect::<Vec<_>>());
        assert_eq!(g.stale_dropped(), 15);
        assert_eq!(
            g.missing(),
            0,
            "the dropped samples were received, not missing"
        );
    }

    #[test]
    fn the_first_judged_sample_after_a_drop_is_a_gap_that_resets_the_window() {
        let mut g = guard();
        for seq in 0..10 {
            check_late(&mut g, seq, MS);
        }
        let taken_at = reading(20).stamp_ns + MS;
        for seq in 10..15 {
            assert!(g.check(&reading(seq), taken_at).stale, "seq {seq}");
        }
        let v = g.check(&reading(15), taken_at);
        assert!(v.accepted && v.reset_window && !v.stale);
        assert!(v.faults.contains(Cause::SEQUENCE_GAP));
    }

    #[test]
    fn samples_lost_to_a_queue_overflow_are_counted_missing_net_of_the_stale_drops() {
        let mut g = guard();
        for seq in 0..10 {
            check_late(&mut g, seq, MS);
        }
        // Taken at sample 100's time: 10..90 never arrive (overflowed), 90..95 arrive 60 to
        // 100 ms old, 95 is 50 ms old (judged).
        let taken_at = reading(100).stamp_ns + MS;
        for seq in 90..95 {
            assert!(g.check(&reading(seq), taken_at).stale, "seq {seq}");
        }
        assert!(g.check(&reading(95), taken_at).accepted);
        assert_eq!((g.stale_dropped(), g.missing()), (5, 80));
    }

    #[test]
    fn a_sensor_clock_slower_than_the_host_within_1000_ppm_is_never_a_backlog() {
        let mut g = guard();
        // One hour at 100 Hz, the sensor's clock 800 ppm slow: the delay grows by 8 us a
        // sample, 2.9 s over the hour, far past the 50 ms deadline were it not tracked.
        for seq in 0..360_000 {
            let r = reading(seq);
            let delay = MS + seq * PERIOD_NS * 800 / 1_000_000;
            assert!(!g.check(&r, r.stamp_ns + delay).stale, "seq {seq}");
        }
        assert_eq!(g.stale_dropped(), 0);
    }

    #[test]
    fn a_sensor_clock_far_slower_than_the_host_ends_in_drops() {
        let mut g = guard();
        // 1 % slow: the delay outgrows the floor's 1000 ppm by 9 ms a second, so past about
        // 5.6 s every sample is older than 50 ms (and the stale deadline stops the rover).
        let mut first_stale = None;
        for seq in 0..1_000 {
            let r = reading(seq);
            let delay = seq * PERIOD_NS / 100;
            if g.check(&r, r.stamp_ns + delay).stale && first_stale.is_none() {
                first_stale = Some(seq);
            }
        }
        let first = first_stale.expect("a clock 1 % slow is caught");
        assert!(
            (540..580).contains(&first),
            "first dropped at sample {first}"
        );
    }

    #[test]
    fn a_resynchronised_clock_restarts_the_delay_floor() {
        let mut g = guard();
        for seq in 0..20 {
            check_late(&mut g, seq, MS);
        }
        // The sensor clock steps back 500 ms: time-order rejections until the resync, then
        // the new clock is the truth and its samples (now 500 ms "older") are not a backlog.
        let back = 500 * MS;
        for seq in 20..60 {
            let mut r = reading(seq);
            r.stamp_ns -= back;
            let v = g.check(&r, r.stamp_ns + back + MS);
            assert!(!v.stale, "seq {seq}");
            if seq >= 29 {
                assert!(v.accepted, "seq {seq}");
            }
        }
    }
}
