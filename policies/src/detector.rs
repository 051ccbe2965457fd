//! The learned detector's decision: residual ratios to a requested level, debounced per level.

use crate::debounce::{VOTE_MAE, VOTE_MSE, VoteMask};
use crate::{AXES, Cause, Debouncer, DetectorConfig, DetectorMode, Level, Residual};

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
