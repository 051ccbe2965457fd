//! Scoring each completed forecast against the samples it predicted.

use serde::{Deserialize, Serialize};

use crate::{AXES, DetectorConfig};

/// The residual of one completed forecast: per-axis MSE and MAE (normalised units) and their
/// ratios to the per-axis thresholds (1.0 = at threshold).
///
/// A forecast issued at tick `t` (from the window ending at sample `t`) predicts samples
/// `t+1 ..= t+output_len`; its residual is complete when sample `t+output_len` arrives.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(bound(
    serialize = "[f32; F]: Serialize",
    deserialize = "[f32; F]: Deserialize<'de>"
))]
pub struct Residual<const F: usize = AXES> {
    /// Sequence number of the sample at which the forecast was issued (the window's last).
    pub issued_seq: u64,
    /// Sequence number of the sample that completed it (the horizon's last).
    pub completed_seq: u64,
    /// Mean squared error per axis over the horizon (normalised units squared).
    pub mse: [f32; F],
    /// Mean absolute error per axis over the horizon (normalised units).
    pub mae: [f32; F],
    /// `mse / mse_threshold` per axis (dimensionless; NaN if the forecast held NaN).
    pub mse_ratio: [f32; F],
    /// `mae / mae_threshold` per axis (dimensionless).
    pub mae_ratio: [f32; F],
}

impl<const F: usize> Residual<F> {
    /// The largest finite MSE or MAE ratio over the axes (0 when none is finite): the
    /// learned detector's score of this forecast, 1 at its threshold.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn largest_ratio(&self) -> f32 {
        self.mse_ratio
            .iter()
            .chain(&self.mae_ratio)
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0f32, f32::max)
    }
}

/// Why a [`ResidualScorer`] cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScorerBuildError {
    /// The forecast horizon is zero samples.
    #[error("residual scorer: output_len = 0, allowed 1 or more samples")]
    ZeroOutputLen,
    /// The number of features is zero.
    #[error("residual scorer: features = 0, allowed 1 or more")]
    ZeroFeatures,
    /// A threshold is not finite and positive.
    #[error("residual scorer: {detector} threshold of axis {axis} = {value}, allowed finite > 0")]
    Threshold {
        /// `"mse"` or `"mae"`.
        detector: &'static str,
        /// Axis index.
        axis: usize,
        /// The value given.
        value: f32,
    },
}

/// Why a tick could not be scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ScoreError {
    /// The forecast slice is not `output_len * features` long.
    #[error(
        "residual scorer: forecast has {found} values, expected output_len x features = {expected}"
    )]
    ForecastLength {
        /// `output_len * features`.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// [`ResidualScorer::issue`] for a sample that is not the one scored last (or before any,
    /// or twice for one sample).
    #[error(
        "residual scorer: forecast issued at sample {seq}, which is not the sample scored last"
    )]
    NotScored {
        /// The sequence number given.
        seq: u64,
    },
}

/// Keeps the forecasts still waiting for their horizon and scores each one when its last sample
/// arrives.
///
/// Storage is decided at construction: at most `output_len` forecasts are pending at once (one
/// per tick, each waiting `output_len` ticks), so the scorer holds `output_len` forecast slots of
/// `output_len x F` values and a ring of the last `output_len` samples. Nothing is allocated
/// afterwards, [`ResidualScorer::reset`] included.
///
/// Sums run in `f64` in horizon order, so a result is a fixed function of its inputs.
#[derive(Debug, Clone)]
pub struct ResidualScorer<const F: usize = AXES> {
    output_len: usize,
    mse_threshold: [f32; F],
    mae_threshold: [f32; F],
    /// `output_len` slots of `output_len * F` values; slot `i % output_len` holds the forecast
    /// issued at tick `i`.
    forecasts: Box<[f32]>,
    /// The issuing sample's sequence number per slot, `None` when the slot is empty.
    issued: Box<[Option<u64>]>,
    /// Ring of the last `output_len` actual samples, slot `i % output_len` = tick `i`.
    actuals: Box<[[f32; F]]>,
    /// Ticks (actual samples) seen since construction or the last reset.
    ticks: u64,
    /// The sample scored last and its slot, until a forecast is issued at it.
    scored: Option<(u64, usize)>,
}

impl<const F: usize> ResidualScorer<F> {
    /// A scorer for forecasts of `output_len` samples of `F` features, with per-axis thresholds
    /// in normalised units (MSE in units squared).
    ///
    /// # Errors
    /// [`ScorerBuildError`] for a zero horizon, zero features or a threshold that is not
    /// finite and positive.
    pub fn new(
        output_len: usize,
        mse_threshold: [f32; F],
        mae_threshold: [f32; F],
    ) -> Result<ResidualScorer<F>, ScorerBuildError> {
        if output_len == 0 {
            return Err(ScorerBuildError::ZeroOutputLen);
        }
        if F == 0 {
            return Err(ScorerBuildError::ZeroFeatures);
        }
        for (detector, thresholds) in [("mse", &mse_threshold), ("mae", &mae_threshold)] {
            for (axis, &value) in thresholds.iter().enumerate() {
                if !(value.is_finite() && value > 0.0) {
                    return Err(ScorerBuildError::Threshold {
                        detector,
                        axis,
                        value,
                    });
                }
            }
        }
        Ok(ResidualScorer {
            output_len,
            mse_threshold,
            mae_threshold,
            forecasts: vec![0.0; output_len * output_len * F].into_boxed_slice(),
            issued: vec![None; output_len].into_boxed_slice(),
            actuals: vec![[0.0; F]; output_len].into_boxed_slice(),
            ticks: 0,
            scored: None,
        })
    }

    /// Forecast horizon in samples.
    pub fn output_len(&self) -> usize {
        self.output_len
    }

    /// Features per sample.
    pub const fn features(&self) -> usize {
        F
    }

    /// Forecasts waiting for their horizon.
    pub fn pending(&self) -> usize {
        self.issued.iter().filter(|slot| slot.is_some()).count()
    }

    /// Drop every pending forecast and sample, as after a gap: the next forecast starts afresh.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (clears `output_len` slots).
    pub fn reset(&mut self) {
        self.issued.fill(None);
        self.ticks = 0;
        self.scored = None;
    }

    /// Feed the tick's actual normalised sample and, if the forecaster issued one at this tick,
    /// its forecast (`output_len x F` values, row-major: row `j` predicts the sample `j + 1`
    /// ticks ahead). Returns the residual of the forecast whose horizon this sample completes.
    /// [`ResidualScorer::score`] then [`ResidualScorer::issue`]: the actual sample is scored
    /// before the new forecast is stored, so a forecast never sees the sample it was issued at.
    ///
    /// # Errors
    /// [`ScoreError::ForecastLength`] if the forecast is not `output_len * F` long; the state
    /// is then unchanged.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: `O(output_len x F)`.
    pub fn push(
        &mut self,
        seq: u64,
        actual: &[f32; F],
        forecast: Option<&[f32]>,
    ) -> Result<Option<Residual<F>>, ScoreError> {
        if let Some(forecast) = forecast {
            self.check_length(forecast)?;
        }
        let residual = self.score(seq, actual);
        if let Some(forecast) = forecast {
            self.issue(seq, forecast)?;
        }
        Ok(residual)
    }

    fn check_length(&self, forecast: &[f32]) -> Result<(), ScoreError> {
        let block = self.output_len * F;
        if forecast.len() == block {
            Ok(())
        } else {
            Err(ScoreError::ForecastLength {
                expected: block,
                found: forecast.len(),
            })
        }
    }

    /// Feed the tick's actual normalised sample: returns the residual of the forecast whose
    /// horizon this sample completes. It needs no forecast issued at this sample, so a tick
    /// can decide on it before the forecaster runs ([`ResidualScorer::issue`] after).
    ///
    /// # Real-time
    /// Does not allocate, lock or block: `O(output_len x F)`.
    pub fn score(&mut self, seq: u64, actual: &[f32; F]) -> Option<Residual<F>> {
        let h = self.output_len;
        let block = h * F;
        let tick = self.ticks;
        let slot = (tick % h as u64) as usize;
        self.actuals[slot] = *actual;
        self.ticks += 1;
        self.scored = Some((seq, slot));

        // The slot of this tick held the forecast issued `h` ticks ago: its horizon ends now.
        self.issued[slot].take().map(|issued_seq| {
            let forecast = &self.forecasts[slot * block..(slot + 1) * block];
            let mut sum_sq = [0.0f64; F];
            let mut sum_abs = [0.0f64; F];
            for (j, row) in forecast.chunks_exact(F).enumerate() {
                // Row j predicts tick `tick - h + 1 + j`.
                let actual_tick = tick + 1 + j as u64 - h as u64;
                let actual = &self.actuals[(actual_tick % h as u64) as usize];
                for axis in 0..F {
                    let error = f64::from(actual[axis]) - f64::from(row[axis]);
                    sum_sq[axis] += error * error;
                    sum_abs[axis] += error.abs();
                }
            }
            let mut result = Residual {
                issued_seq,
                completed_seq: seq,
                mse: [0.0; F],
                mae: [0.0; F],
                mse_ratio: [0.0; F],
                mae_ratio: [0.0; F],
            };
            let inv_h = 1.0 / h as f64;
            for axis in 0..F {
                let mse = sum_sq[axis] * inv_h;
                let mae = sum_abs[axis] * inv_h;
                result.mse[axis] = mse as f32;
                result.mae[axis] = mae as f32;
                result.mse_ratio[axis] = (mse / f64::from(self.mse_threshold[axis])) as f32;
                result.mae_ratio[axis] = (mae / f64::from(self.mae_threshold[axis])) as f32;
            }
            result
        })
    }

    /// Store the forecast issued at sample `seq`, the sample [`ResidualScorer::score`]d last
    /// (`output_len x F` values, row-major: row `j` predicts the sample `j + 1` ticks ahead).
    ///
    /// # Errors
    /// [`ScoreError::ForecastLength`] for a forecast of the wrong length,
    /// [`ScoreError::NotScored`] when `seq` is not the sample scored last or a forecast was
    /// already issued at it; the state is then unchanged.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: copies `output_len x F` values.
    pub fn issue(&mut self, seq: u64, forecast: &[f32]) -> Result<(), ScoreError> {
        self.check_length(forecast)?;
        let slot = match self.scored {
            Some((scored, slot)) if scored == seq => slot,
            _ => return Err(ScoreError::NotScored { seq }),
        };
        let block = self.output_len * F;
        self.forecasts[slot * block..(slot + 1) * block].copy_from_slice(forecast);
        self.issued[slot] = Some(seq);
        self.scored = None;
        Ok(())
    }
}

impl ResidualScorer<AXES> {
    /// A scorer with the thresholds of a detector configuration (validated before).
    ///
    /// # Errors
    /// [`ScorerBuildError`] as [`ResidualScorer::new`].
    pub fn from_config(
        config: &DetectorConfig,
        output_len: usize,
    ) -> Result<ResidualScorer<AXES>, ScorerBuildError> {
        ResidualScorer::new(
            output_len,
            config.mse_threshold.map(|x| x as f32),
            config.mae_threshold.map(|x| x as f32),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const H: usize = 3;

    fn scorer() -> ResidualScorer<2> {
        ResidualScorer::new(H, [0.5, 1.0], [0.5, 2.0]).unwrap()
    }

    /// A forecast whose every row is `value` on both axes.
    fn flat(value: f32) -> [f32; H * 2] {
        [value; H * 2]
    }

    #[test]
    fn residual_arrives_when_the_horizons_last_sample_does() {
        let mut s = scorer();
        // Forecast issued at tick 0 covers ticks 1, 2, 3.
        assert_eq!(s.push(10, &[0.0, 0.0], Some(&flat(1.0))).unwrap(), None);
        assert_eq!(s.push(11, &[1.0, 1.0], None).unwrap(), None);
        assert_eq!(s.push(12, &[1.0, 1.0], None).unwrap(), None);
        let r = s.push(13, &[1.0, 1.0], None).unwrap().unwrap();
        assert_eq!(r.issued_seq, 10);
        assert_eq!(r.completed_seq, 13);
        // Exact forecast: the sample it was issued at (0.0) is not part of the horizon.
        assert_eq!(r.mse, [0.0, 0.0]);
        assert_eq!(r.mae, [0.0, 0.0]);
        assert_eq!(s.push(14, &[1.0, 1.0], None).unwrap(), None);
    }

    #[test]
    fn scoring_before_issuing_gives_what_push_gives() {
        // The supervisor decides on a sample (score) before it forecasts from it (issue).
        let mut one = scorer();
        let mut two = scorer();
        for seq in 0..20u64 {
            let actual = [seq as f32 * 0.1, -(seq as f32) * 0.2];
            let forecast = flat(seq as f32 * 0.05);
            let pushed = one.push(seq, &actual, Some(&forecast)).unwrap();
            let scored = two.score(seq, &actual);
            two.issue(seq, &forecast).unwrap();
            assert_eq!(pushed, scored, "seq {seq}");
        }
    }

    #[test]
    fn a_forecast_is_issued_only_at_the_sample_scored_last_and_once() {
        let mut s = scorer();
        assert_eq!(
            s.issue(0, &flat(1.0)),
            Err(ScoreError::NotScored { seq: 0 })
        );
        s.score(7, &[0.0, 0.0]);
        assert_eq!(
            s.issue(6, &flat(1.0)),
            Err(ScoreError::NotScored { seq: 6 })
        );
        assert!(matches!(
            s.issue(7, &[0.0; 2]),
            Err(ScoreError::ForecastLength { .. })
        ));
        s.issue(7, &flat(1.0)).unwrap();
        assert_eq!(
            s.issue(7, &flat(1.0)),
            Err(ScoreError::NotScored { seq: 7 })
        );
        assert_eq!(s.pending(), 1);
        s.reset();
        assert_eq!(
            s.issue(7, &flat(1.0)),
            Err(ScoreError::NotScored { seq: 7 })
        );
    }

    #[test]
    fn mse_mae_and_ratios_per_axis() {
        let mut s = scorer();
        // Axis 0 predicted 0, axis 1 predicted 0 for all three steps.
        s.push(0, &[0.0, 0.0], Some(&[0.0; H * 2])).unwrap();
        s.push(1, &[1.0, 2.0], None).unwrap();
        s.push(2, &[-1.0, 0.0], None).unwrap();
        let r = s.push(3, &[2.0, -2.0], None).unwrap().unwrap();
        // axis 0: errors 1, -1, 2 -> mse (1 + 1 + 4) / 3 = 2, mae 4 / 3.
        // axis 1: errors 2, 0, -2 -> mse 8 / 3, mae 4 / 3.
        assert_eq!(r.mse, [2.0, (8.0f64 / 3.0) as f32]);
        assert_eq!(r.mae, [(4.0f64 / 3.0) as f32, (4.0f64 / 3.0) as f32]);
        assert_eq!(r.mse_ratio, [4.0, (8.0f64 / 3.0) as f32]);
        assert_eq!(r.mae_ratio, [(8.0f64 / 3.0) as f32, (2.0f64 / 3.0) as f32]);
    }

    #[test]
    fn forecast_rows_align_with_their_steps() {
        let mut s = scorer();
        // Row j predicts j + 1 on both axes; actuals 1, 2, 3 match exactly.
        s.push(0, &[0.0, 0.0], Some(&[1.0, 1.0, 2.0, 2.0, 3.0, 3.0]))
            .unwrap();
        s.push(1, &[1.0, 1.0], None).unwrap();
        s.push(2, &[2.0, 2.0], None).unwrap();
        let r = s.push(3, &[3.0, 3.0], None).unwrap().unwrap();
        assert_eq!(r.mse, [0.0, 0.0]);
    }

    #[test]
    fn one_forecast_per_tick_completes_one_per_tick() {
        let mut s = scorer();
        let mut completed = Vec::new();
        for seq in 0..10u64 {
            if let Some(r) = s.push(seq, &[0.0, 0.0], Some(&flat(0.0))).unwrap() {
                assert_eq!(r.completed_seq, r.issued_seq + H as u64);
                completed.push(r.issued_seq);
            }
            assert!(s.pending() <= H);
        }
        assert_eq!(completed, (0..7).collect::<Vec<_>>());
    }

    #[test]
    fn reset_drops_pending_forecasts() {
        let mut s = scorer();
        s.push(0, &[0.0, 0.0], Some(&flat(5.0))).unwrap();
        s.push(1, &[0.0, 0.0], Some(&flat(5.0))).unwrap();
        s.reset();
        assert_eq!(s.pending(), 0);
        for seq in 2..10 {
            assert_eq!(s.push(seq, &[0.0, 0.0], None).unwrap(), None);
        }
    }

    #[test]
    fn wrong_forecast_length_is_an_error_and_changes_nothing() {
        let mut s = scorer();
        assert_eq!(
            s.push(0, &[0.0, 0.0], Some(&[0.0; 5])),
            Err(ScoreError::ForecastLength {
                expected: 6,
                found: 5
            })
        );
        assert_eq!(s.pending(), 0);
    }

    #[test]
    fn non_finite_forecast_gives_non_finite_ratio() {
        let mut s = scorer();
        let mut forecast = flat(0.0);
        forecast[0] = f32::NAN;
        s.push(0, &[0.0, 0.0], Some(&forecast)).unwrap();
        s.push(1, &[0.0, 0.0], None).unwrap();
        s.push(2, &[0.0, 0.0], None).unwrap();
        let r = s.push(3, &[0.0, 0.0], None).unwrap().unwrap();
        assert!(r.mse_ratio[0].is_nan());
        assert_eq!(r.mse_ratio[1], 0.0);
    }

    #[test]
    fn bad_construction_is_refused() {
        assert_eq!(
            ResidualScorer::<2>::new(0, [1.0; 2], [1.0; 2]).unwrap_err(),
            ScorerBuildError::ZeroOutputLen
        );
        assert_eq!(
            ResidualScorer::<2>::new(5, [1.0, 0.0], [1.0; 2]).unwrap_err(),
            ScorerBuildError::Threshold {
                detector: "mse",
                axis: 1,
                value: 0.0
            }
        );
        assert!(matches!(
            ResidualScorer::<2>::new(5, [1.0; 2], [f32::NAN, 1.0]),
            Err(ScorerBuildError::Threshold {
                detector: "mae",
                axis: 0,
                ..
            })
        ));
    }

    #[test]
    fn paper_thresholds_from_config() {
        let s = ResidualScorer::from_config(&DetectorConfig::default(), 5).unwrap();
        assert_eq!(s.mse_threshold, [0.04, 0.04, 0.04, 0.02, 0.05, 0.04]);
        assert_eq!(s.mae_threshold, [0.25; 6]);
        assert_eq!(s.output_len(), 5);
        assert_eq!(s.features(), 6);
    }
}
