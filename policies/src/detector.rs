//! The learned detector's decision: residual ratios to a requested level, debounced per level.

use serde::{Deserialize, Serialize};

use crate::checks::{MAX_DURATION_MS, MIN_POSITIVE, MIN_THRESHOLD, check_closed, check_count};
use crate::debounce::{VOTE_MAE, VOTE_MSE, VoteMask};
use crate::{AXES, Cause, ConfigError, DebounceConfig, Debouncer, Level, Residual};

/// Turns each judged forecast's residual ratios into a requested level, with one
/// [`Debouncer`] per level (Warning, SlowDown, EmergencyStop). The requested level is the most
/// severe one whose debounce holds; it stays as it is on ticks without a residual.
#[derive(Debug, Clone)]
pub struct Detector {
    mode: DetectorMode,
    /// Warning, SlowDown, EmergencyStop.
    levels: [Debouncer; 3],
    requested: Level,
    cause: Cause,
    over_threshold: Cause,
}

/// Index into `Detector::levels` of a level above Nominal.
const LEVELS: [Level; 3] = [Level::Warning, Level::SlowDown, Level::EmergencyStop];

fn vote_cause(mask: VoteMask) -> Cause {
    let mut cause = Cause::from_axis_mask(mask);
    if mask & VOTE_MSE != 0 {
        cause |= Cause::MSE;
    }
    if mask & VOTE_MAE != 0 {
        cause |= Cause::MAE;
    }
    cause
}

impl Detector {
    /// A detector from a validated configuration.
    pub fn new(config: &DetectorConfig) -> Detector {
        let debouncer = |level| {
            Debouncer::new(
                config.debounce(level).expect("levels above nominal"),
                config.release_ratio,
            )
        };
        Detector {
            mode: config.mode,
            levels: LEVELS.map(debouncer),
            requested: Level::Nominal,
            cause: Cause::NONE,
            over_threshold: Cause::NONE,
        }
    }

    /// The level the detector requests (as of its latest judged forecast).
    #[inline]
    pub fn requested(&self) -> Level {
        self.requested
    }

    /// Why: the axes and detectors of the counted forecasts in the requested level's window
    /// (empty at Nominal).
    #[inline]
    pub fn cause(&self) -> Cause {
        self.cause
    }

    /// The axes and detectors over their plain threshold (ratio >= 1) on the latest judged
    /// forecast, whatever the level.
    #[inline]
    pub fn over_threshold(&self) -> Cause {
        self.over_threshold
    }

    /// The debouncer of `level` (`None` for Nominal), for status and tests.
    pub fn debouncer(&self, level: Level) -> Option<&Debouncer> {
        LEVELS
            .iter()
            .position(|&l| l == level)
            .map(|index| &self.levels[index])
    }

    /// Forget all evidence: the window was reset, the detector is blind until it refills.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self) {
        for debouncer in &mut self.levels {
            debouncer.reset();
        }
        self.requested = Level::Nominal;
        self.cause = Cause::NONE;
        self.over_threshold = Cause::NONE;
    }

    /// Judge one completed forecast; returns the requested level.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn judge(&mut self, residual: &Residual<AXES>) -> Level {
        // The detector a mode does not use reads as zero, so it neither votes nor is named.
        let unused = [0.0f32; AXES];
        let (mse, mae) = match self.mode {
            DetectorMode::Mse => (&residual.mse_ratio, &unused),
            DetectorMode::Mae => (&unused, &residual.mae_ratio),
            DetectorMode::Either | DetectorMode::Both => (&residual.mse_ratio, &residual.mae_ratio),
        };
        let mut combined = [0.0f32; AXES];
        let mut over: VoteMask = 0;
        for axis in 0..AXES {
            // NaN becomes +inf so that every mode treats a diverged forecast as over threshold.
            let m = if mse[axis].is_nan() {
                f32::INFINITY
            } else {
                mse[axis]
            };
            let a = if mae[axis].is_nan() {
                f32::INFINITY
            } else {
                mae[axis]
            };
            combined[axis] = match self.mode {
                DetectorMode::Mse => m,
                DetectorMode::Mae => a,
                DetectorMode::Either => m.max(a),
                DetectorMode::Both => m.min(a),
            };
            if combined[axis] >= 1.0 {
                over |= 1 << axis;
                if m >= 1.0 {
                    over |= VOTE_MSE;
                }
                if a >= 1.0 {
                    over |= VOTE_MAE;
                }
            }
        }
        self.over_threshold = vote_cause(over);

        self.requested = Level::Nominal;
        self.cause = Cause::NONE;
        for (index, debouncer) in self.levels.iter_mut().enumerate() {
            if debouncer.update(&combined, mse, mae) {
                self.requested = LEVELS[index];
                self.cause = vote_cause(debouncer.window_votes());
            }
        }
        self.requested
    }
}

/// The paper's MSE thresholds per axis (accel x, y, z, gyro x, y, z), normalised units squared.
pub const PAPER_MSE_THRESHOLD: [f64; AXES] = [0.04, 0.04, 0.04, 0.02, 0.05, 0.04];
/// The paper's MAE thresholds per axis, normalised units.
pub const PAPER_MAE_THRESHOLD: [f64; AXES] = [0.25; AXES];

/// How the per-axis MSE and MAE ratios combine into the one ratio an axis votes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DetectorMode {
    /// MSE ratio only (the paper: catches abrupt motion and slip).
    Mse,
    /// MAE ratio only (the paper: fewer minor motions, still every tip-over risk).
    Mae,
    /// The larger of the two: an axis votes when either detector fires (the default).
    Either,
    /// The smaller of the two: an axis votes only when both fire.
    Both,
}

impl DetectorMode {
    /// The name used in TOML.
    pub const fn name(self) -> &'static str {
        match self {
            DetectorMode::Mse => "mse",
            DetectorMode::Mae => "mae",
            DetectorMode::Either => "either",
            DetectorMode::Both => "both",
        }
    }
}

/// `[detector]`: thresholds, how the detectors combine, hysteresis, and the level while blind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DetectorConfig {
    /// How MSE and MAE ratios combine per axis.
    pub mode: DetectorMode,
    /// MSE threshold per axis (normalised units squared; accel x, y, z, gyro x, y, z).
    pub mse_threshold: [f64; AXES],
    /// MAE threshold per axis (normalised units).
    pub mae_threshold: [f64; AXES],
    /// While a level is requested its axes keep voting down to `severity * release_ratio`
    /// (dimensionless, 1e-3 <= x <= 1; 1 is no hysteresis).
    pub release_ratio: f64,
    /// Level requested while the forecaster window refills and the detector cannot judge.
    pub refill_level: Level,
    /// Longest the detector may stay blind, from the refill's start, before the window
    /// refilling asks EmergencyStop (ms, 100 to 3.6e6): input that breaks the window again
    /// and again (a NaN or a lost sample every few samples) must not leave the learned
    /// detector blind for ever at `refill_level`. Must exceed one refill (`input_len +
    /// output_len` samples, and `forecast_every` more), or every refill stops the rover.
    pub max_blind_ms: f64,
    /// Forecast every this many accepted samples (1 to 100; 1: every sample): the forecaster
    /// still takes every sample, but the LSTM runs on every k-th, from the first full window
    /// on, so residuals (and the debounce's judged ticks) come k samples apart. For a computer
    /// that cannot forecast within its budget at every sample; the paper windows its data
    /// with a step of 10.
    pub forecast_every: u32,
    /// Debounce of the Warning level.
    pub warning: DebounceConfig,
    /// Debounce of the SlowDown level.
    pub slow_down: DebounceConfig,
    /// Debounce of the EmergencyStop level.
    pub emergency_stop: DebounceConfig,
}

impl Default for DetectorConfig {
    fn default() -> DetectorConfig {
        DetectorConfig {
            mode: DetectorMode::Either,
            mse_threshold: PAPER_MSE_THRESHOLD,
            mae_threshold: PAPER_MAE_THRESHOLD,
            release_ratio: 0.8,
            refill_level: Level::Warning,
            // Nearly 7 refills of the paper's model at 100 Hz (300 ms each).
            max_blind_ms: 2000.0,
            forecast_every: 1,
            // Measured (models/policy_sim.toml says how): the earlier 2-of-3 at severity 1
            // gave 417 false Warnings, 114 false SlowDowns and 10 false stops per hour of
            // simulated normal driving.
            warning: DebounceConfig {
                enabled: true,
                k_axes: 1,
                n_ticks: 12,
                m_ticks: 20,
                severity: 3.0,
            },
            slow_down: DebounceConfig {
                enabled: true,
                k_axes: 2,
                n_ticks: 12,
                m_ticks: 20,
                severity: 5.0,
            },
            emergency_stop: DebounceConfig {
                enabled: true,
                k_axes: 2,
                n_ticks: 12,
                m_ticks: 20,
                severity: 5.0,
            },
        }
    }
}

impl DetectorConfig {
    /// The debounce of `level` (`None` for `Nominal`).
    pub fn debounce(&self, level: Level) -> Option<&DebounceConfig> {
        match level {
            Level::Nominal => None,
            Level::Warning => Some(&self.warning),
            Level::SlowDown => Some(&self.slow_down),
            Level::EmergencyStop => Some(&self.emergency_stop),
        }
    }

    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        for (axis, value) in self.mse_threshold.iter().enumerate() {
            check_closed(
                &format!("detector.mse_threshold[{axis}]"),
                *value,
                MIN_THRESHOLD,
                1.0e6,
            )?;
        }
        for (axis, value) in self.mae_threshold.iter().enumerate() {
            check_closed(
                &format!("detector.mae_threshold[{axis}]"),
                *value,
                MIN_THRESHOLD,
                1.0e6,
            )?;
        }
        check_closed(
            "detector.release_ratio",
            self.release_ratio,
            MIN_POSITIVE,
            1.0,
        )?;
        check_count("detector.forecast_every", self.forecast_every, 1, 100)?;
        check_closed(
            "detector.max_blind_ms",
            self.max_blind_ms,
            100.0,
            MAX_DURATION_MS,
        )?;
        self.warning.validate("warning")?;
        self.slow_down.validate("slow_down")?;
        self.emergency_stop.validate("emergency_stop")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn residual(mse_ratio: [f32; AXES], mae_ratio: [f32; AXES]) -> Residual {
        Residual {
            issued_seq: 0,
            completed_seq: 5,
            mse: [0.0; AXES],
            mae: [0.0; AXES],
            mse_ratio,
            mae_ratio,
        }
    }

    fn over(axes: &[usize], value: f32) -> [f32; AXES] {
        let mut r = [0.1; AXES];
        for &axis in axes {
            r[axis] = value;
        }
        r
    }

    #[test]
    fn quiet_residuals_are_nominal() {
        let mut d = Detector::new(&crate::testing::fast_detector());
        for _ in 0..10 {
            assert_eq!(d.judge(&residual([0.5; AXES], [0.9; AXES])), Level::Nominal);
        }
        assert_eq!(d.over_threshold(), Cause::NONE);
    }

    #[test]
    fn default_ladder_by_axis_count() {
        // One axis: Warning after 2 forecasts; two axes: SlowDown after 3; three at 1.5x:
        // EmergencyStop after 3.
        let config = crate::testing::fast_detector();
        let mut d = Detector::new(&config);
        let one = residual(over(&[0], 3.0), over(&[], 0.0));
        assert_eq!(d.judge(&one), Level::Nominal);
        assert_eq!(d.judge(&one), Level::Warning);
        assert_eq!(d.cause(), Cause::ACCEL_X | Cause::MSE);

        let mut d = Detector::new(&config);
        let two = residual(over(&[1, 3], 1.2), over(&[], 0.0));
        assert_eq!(d.judge(&two), Level::Nominal);
        assert_eq!(d.judge(&two), Level::Warning);
        assert_eq!(d.judge(&two), Level::SlowDown);

        let mut d = Detector::new(&config);
        let three = residual(over(&[], 0.0), over(&[0, 1, 4], 1.5));
        d.judge(&three);
        d.judge(&three);
        assert_eq!(d.judge(&three), Level::EmergencyStop);
        assert_eq!(
            d.cause(),
            Cause::ACCEL_X | Cause::ACCEL_Y | Cause::GYRO_Y | Cause::MAE
        );
    }

    #[test]
    fn mode_selects_the_detector() {
        let mse_only = residual(over(&[2], 5.0), over(&[], 0.0));
        let both = residual(over(&[2], 5.0), over(&[2], 5.0));
        for (mode, input, expect_warning) in [
            (DetectorMode::Mse, &mse_only, true),
            (DetectorMode::Mae, &mse_only, false),
            (DetectorMode::Either, &mse_only, true),
            (DetectorMode::Both, &mse_only, false),
            (DetectorMode::Both, &both, true),
        ] {
            let mut d = Detector::new(&DetectorConfig {
                mode,
                ..crate::testing::fast_detector()
            });
            d.judge(input);
            let level = d.judge(input);
            assert_eq!(level == Level::Warning, expect_warning, "{mode:?}");
        }
    }

    #[test]
    fn unused_detector_is_not_named() {
        let mut d = Detector::new(&DetectorConfig {
            mode: DetectorMode::Mae,
            ..crate::testing::fast_detector()
        });
        let r = residual(over(&[2], 5.0), over(&[2], 5.0));
        d.judge(&r);
        d.judge(&r);
        assert_eq!(d.cause(), Cause::ACCEL_Z | Cause::MAE);
    }

    #[test]
    fn nan_ratio_is_over_threshold_in_every_mode() {
        for mode in [
            DetectorMode::Mse,
            DetectorMode::Mae,
            DetectorMode::Either,
            DetectorMode::Both,
        ] {
            let mut d = Detector::new(&DetectorConfig {
                mode,
                ..crate::testing::fast_detector()
            });
            let r = residual([f32::NAN; AXES], [f32::NAN; AXES]);
            for _ in 0..3 {
                d.judge(&r);
            }
            assert_eq!(d.requested(), Level::EmergencyStop, "{mode:?}");
        }
    }

    #[test]
    fn reset_forgets_the_request() {
        let mut d = Detector::new(&crate::testing::fast_detector());
        let r = residual(over(&[0], 3.0), over(&[], 0.0));
        d.judge(&r);
        d.judge(&r);
        assert_eq!(d.requested(), Level::Warning);
        d.reset();
        assert_eq!(d.requested(), Level::Nominal);
        assert_eq!(d.judge(&r), Level::Nominal, "evidence starts again");
    }
}
