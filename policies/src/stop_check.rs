//! Stop effectiveness: does the rover come to rest when it is told to stop?
//!
//! `SafetyCommand` has no acknowledgement, and a drive can fail to follow a stop: brakes that
//! fail, wheels that slide on a slope, a controller that ignores the command, a tip-over
//! already under way. The IMU shows which: a rover at rest turns at the gyro's bias and its
//! specific force is constant; a rover rolling over real ground turns and shakes.
//!
//! [`MotionGuard`] reads every accepted raw sample and gives a motion score: the larger of the
//! gyro rate's norm over `gyro_rest_radps` and the accelerometer's departure from its slow
//! mean (time constant `mean_time_constant_ms`, so a tilt the stop left behind fades and the
//! sensor's bias and scale errors cancel) over `accel_rest_mps2`, low-passed with
//! `filter_time_constant_ms` so that one noisy sample or one knock is not motion. The score is
//! scale-free: at 1 the rover moves.
//!
//! The policy ([`crate::Policy`]) judges the score only while a stop is in force: once an
//! EmergencyStop has been published for `stopping_time_ms` (the rover's stopping model:
//! actuation delay plus top speed over braking deceleration, from its profile) plus
//! `margin_ms`, a moving score from a sample taken since then requests EmergencyStop
//! `STOP_INEFFECTIVE` (a reading from before, the last one of a dropout, is never judged). It
//! latches (the operator must look at a rover that did not stop), and once the stop is judged
//! a reset is refused while the rover still moves; before that the rover may still be braking
//! and a reset of the stop's own cause is the operator's call, as without the check.
//!
//! What it cannot see: a rover sliding at constant velocity without vibration or rotation on
//! a smooth surface looks at rest to an accelerometer and a gyro alike.

use serde::{Deserialize, Serialize};

use crate::checks::{ConfigError, MAX_DURATION_MS, MIN_DURATION_MS, MIN_POSITIVE, check_closed};

/// A stamp interval longer than this many time constants of the slow mean restarts the
/// filters from the next sample instead of averaging across the hole.
const RESTART_AFTER_TIME_CONSTANTS: f64 = 5.0;

/// `[stop_check]`: whether a stop brings the rover to rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopCheckConfig {
    /// Whether the check may request EmergencyStop at all.
    pub enabled: bool,
    /// The rover's stopping time from its top speed, ms: the profile's actuation delay plus
    /// top speed over braking deceleration (a rover profile sets it).
    pub stopping_time_ms: f64,
    /// Added to the stopping time before motion is judged, ms.
    pub margin_ms: f64,
    /// Gyro rate norm at which the rover is turning, rad/s (above any MEMS gyro's bias).
    pub gyro_rest_radps: f64,
    /// Departure of the specific force from its slow mean at which the rover is shaking or
    /// accelerating, m/s^2.
    pub accel_rest_mps2: f64,
    /// Time constant of the slow mean of the specific force, ms.
    pub mean_time_constant_ms: f64,
    /// Time constant of the low-pass on the motion score, ms.
    pub filter_time_constant_ms: f64,
}

impl Default for StopCheckConfig {
    /// On, with the AsguardIV-like rover's stopping time (`profiles/asguard.toml`: 50 ms
    /// actuation delay, 0.5 m/s top speed, 1 m/s^2 braking: 550 ms).
    fn default() -> StopCheckConfig {
        StopCheckConfig {
            enabled: true,
            stopping_time_ms: 550.0,
            margin_ms: 1000.0,
            gyro_rest_radps: 0.05,
            accel_rest_mps2: 0.3,
            mean_time_constant_ms: 150.0,
            filter_time_constant_ms: 100.0,
        }
    }
}

impl StopCheckConfig {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        for (key, value) in [
            ("stop_check.stopping_time_ms", self.stopping_time_ms),
            ("stop_check.margin_ms", self.margin_ms),
        ] {
            check_closed(key, value, 0.0, MAX_DURATION_MS)?;
        }
        for (key, value) in [
            (
                "stop_check.mean_time_constant_ms",
                self.mean_time_constant_ms,
            ),
            (
                "stop_check.filter_time_constant_ms",
                self.filter_time_constant_ms,
            ),
        ] {
            check_closed(key, value, MIN_DURATION_MS, 60_000.0)?;
        }
        check_closed(
            "stop_check.gyro_rest_radps",
            self.gyro_rest_radps,
            MIN_POSITIVE,
            100.0,
        )?;
        check_closed(
            "stop_check.accel_rest_mps2",
            self.accel_rest_mps2,
            MIN_POSITIVE,
            1000.0,
        )
    }

    /// How long a stop holds before motion is judged (the stopping time plus the margin), ns.
    pub fn judge_after_ns(&self) -> u64 {
        crate::units::ms_to_ns(self.stopping_time_ms + self.margin_ms)
    }
}

/// One motion guard update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MotionReading {
    /// The low-passed motion score: at 1 or above the rover moves.
    pub score: f32,
}

impl MotionReading {
    /// Whether the IMU shows the rover moving.
    #[inline]
    pub fn moving(&self) -> bool {
        // NaN never comes out of the guard (non-finite samples are skipped); were it to, it
        // would count as motion.
        self.score.is_nan() || self.score >= 1.0
    }
}

/// The motion score from raw samples; see the module docs.
#[derive(Debug, Clone)]
pub struct MotionGuard {
    gyro_rest_radps: f64,
    accel_rest_mps2: f64,
    mean_time_constant_s: f64,
    filter_time_constant_s: f64,
    restart_after_ns: u64,
    /// The slow mean of the specific force; `None` before the first sample and after a hole.
    mean: Option<[f64; 3]>,
    score: f64,
    last_stamp_ns: u64,
}

impl MotionGuard {
    /// A guard from a validated configuration.
    pub fn new(config: &StopCheckConfig) -> MotionGuard {
        let mean_time_constant_s = config.mean_time_constant_ms * 1.0e-3;
        MotionGuard {
            gyro_rest_radps: config.gyro_rest_radps,
            accel_rest_mps2: config.accel_rest_mps2,
            mean_time_constant_s,
            filter_time_constant_s: config.filter_time_constant_ms * 1.0e-3,
            restart_after_ns: (mean_time_constant_s * RESTART_AFTER_TIME_CONSTANTS * 1.0e9) as u64,
            mean: None,
            score: 0.0,
            last_stamp_ns: 0,
        }
    }

    /// One raw sample (m/s^2, rad/s; the sensor frame serves: only norms are used) at its
    /// stamp. A non-finite sample, or one stamped at or before the last, leaves the guard as
    /// it was (the sample guard rejects the latter before the tick feeds it); a hole longer
    /// than five slow time constants starts the mean afresh, with the score as it was.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn update(
        &mut self,
        stamp_ns: u64,
        accel_mps2: [f32; 3],
        gyro_radps: [f32; 3],
    ) -> MotionReading {
        let finite = accel_mps2.iter().chain(&gyro_radps).all(|x| x.is_finite());
        if !finite {
            return self.reading();
        }
        let a = accel_mps2.map(f64::from);
        let dt_ns = stamp_ns.saturating_sub(self.last_stamp_ns);
        match self.mean {
            Some(mean) if dt_ns > 0 && dt_ns <= self.restart_after_ns => {
                let dt_s = dt_ns as f64 * 1.0e-9;
                let departure = norm([a[0] - mean[0], a[1] - mean[1], a[2] - mean[2]]);
                let turning = norm(gyro_radps.map(f64::from));
                let raw = (turning / self.gyro_rest_radps).max(departure / self.accel_rest_mps2);
                let alpha = dt_s / (self.filter_time_constant_s + dt_s);
                self.score += (raw - self.score) * alpha;
                let beta = dt_s / (self.mean_time_constant_s + dt_s);
                self.mean = Some([0, 1, 2].map(|k| mean[k] + (a[k] - mean[k]) * beta));
                self.last_stamp_ns = stamp_ns;
            }
            Some(_) if dt_ns == 0 => {}
            _ => {
                self.mean = Some(a);
                self.last_stamp_ns = stamp_ns;
            }
        }
        self.reading()
    }

    fn reading(&self) -> MotionReading {
        MotionReading {
            score: self.score as f32,
        }
    }
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD_NS: u64 = 10_000_000;
    const G: f32 = 9.806_65;

    /// Feeds `n` samples from `start` (in periods) made by `sample(i)`; the last reading.
    fn feed(
        guard: &mut MotionGuard,
        start: u64,
        n: u64,
        sample: impl Fn(u64) -> ([f32; 3], [f32; 3]),
    ) -> MotionReading {
        let mut last = guard.reading();
        for i in start..start + n {
            let (a, w) = sample(i);
            last = guard.update(i * PERIOD_NS, a, w);
        }
        last
    }

    /// Deterministic noise in [-1, 1].
    fn noise(i: u64, k: u64) -> f32 {
        let x = (i
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(k * 1_442_695_040_888_963_407)
            >> 40) as f32;
        x / (1u64 << 23) as f32 * 2.0 - 1.0
    }

    #[test]
    fn a_rover_at_rest_on_a_slope_with_a_biased_noisy_imu_is_at_rest() {
        let mut g = MotionGuard::new(&StopCheckConfig::default());
        // 20 degrees of pitch, accel bias 0.2 m/s^2 and noise 0.05, gyro bias 0.01 rad/s.
        let (s, c) = 20f32.to_radians().sin_cos();
        let r = feed(&mut g, 1, 500, |i| {
            (
                [
                    G * s + 0.2 + 0.05 * noise(i, 0),
                    0.05 * noise(i, 1),
                    G * c + 0.05 * noise(i, 2),
                ],
                [0.01 + 0.002 * noise(i, 3), 0.002 * noise(i, 4), 0.0],
            )
        });
        assert!(!r.moving(), "score {}", r.score);
        assert!(r.score < 0.5, "score {}", r.score);
    }

    #[test]
    fn rolling_over_rough_ground_and_turning_are_motion() {
        let mut g = MotionGuard::new(&StopCheckConfig::default());
        feed(&mut g, 1, 100, |_| ([0.0, 0.0, G], [0.0; 3]));
        // Vibration of 1 m/s^2 at 5 Hz on z (rough ground), no rotation.
        let shaking = feed(&mut g, 101, 100, |i| {
            let t = i as f32 * 0.01;
            (
                [0.0, 0.0, G + (std::f32::consts::TAU * 5.0 * t).sin()],
                [0.0; 3],
            )
        });
        assert!(shaking.moving(), "shaking: score {}", shaking.score);
        // A smooth turn in place at 0.2 rad/s.
        let mut g = MotionGuard::new(&StopCheckConfig::default());
        feed(&mut g, 1, 100, |_| ([0.0, 0.0, G], [0.0; 3]));
        let turning = feed(&mut g, 101, 100, |_| ([0.0, 0.0, G], [0.0, 0.0, 0.2]));
        assert!(turning.moving(), "turning: score {}", turning.score);
    }

    #[test]
    fn one_knock_is_not_motion_and_the_mean_forgets_a_new_tilt() {
        let mut g = MotionGuard::new(&StopCheckConfig::default());
        feed(&mut g, 1, 100, |_| ([0.0, 0.0, G], [0.0; 3]));
        // One sample 2 m/s^2 off, and one 0.3 rad/s.
        let knock = g.update(101 * PERIOD_NS, [2.0, 0.0, G], [0.3, 0.0, 0.0]);
        assert!(!knock.moving(), "knock: score {}", knock.score);
        // The rover settles 5 degrees further pitched: the departure fades with the mean.
        let (s, c) = 5f32.to_radians().sin_cos();
        let settled = feed(&mut g, 102, 150, |_| ([G * s, 0.0, G * c], [0.0; 3]));
        assert!(!settled.moving(), "settled: score {}", settled.score);
    }

    #[test]
    fn non_finite_samples_and_repeated_stamps_leave_the_score_alone() {
        let mut g = MotionGuard::new(&StopCheckConfig::default());
        feed(&mut g, 1, 100, |_| ([0.0, 0.0, G], [0.0, 0.0, 0.2]));
        let before = g.reading();
        assert_eq!(
            g.update(101 * PERIOD_NS, [f32::NAN, 0.0, G], [0.0; 3]),
            before
        );
        assert_eq!(g.update(100 * PERIOD_NS, [5.0, 0.0, G], [3.0; 3]), before);
    }

    #[test]
    fn validation_names_the_key() {
        let bad = StopCheckConfig {
            gyro_rest_radps: 0.0,
            ..StopCheckConfig::default()
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("stop_check.gyro_rest_radps"), "{err}");
        let bad = StopCheckConfig {
            margin_ms: f64::NAN,
            ..StopCheckConfig::default()
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("stop_check.margin_ms"), "{err}");
        StopCheckConfig::default().validate().unwrap();
    }
}
