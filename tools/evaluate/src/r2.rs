//! Forecast R^2, the paper's metric, from the forecasts the supervisor's tick actually made.
//!
//! scikit-learn's `r2_score` with each forecast step one row and each axis one output (as the
//! training crate flattens it, `r2_score(y.reshape(-1, 6), p.reshape(-1, 6))`, the uniform
//! average over axes): per axis `1 - SS_res / SS_tot`. Both sums come without keeping the
//! forecasts: `SS_res` is `output_len` times each completed forecast's MSE (the residual
//! scorer's), and `SS_tot` follows from the count, sum and sum of squares of the actual
//! (normalised) samples of every completed horizon. Those statistics add up over trials, so
//! the pooled R^2 of many trials is exact too.

use serde::Serialize;
use tipguard_lstm_kernel::ModelFile;
use tipguard_trials::Trial;
use tipguard_wire::AXES;

use crate::run::TickTrace;

/// Sufficient statistics of R^2 per axis.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct R2Stats {
    /// Forecast steps scored (rows), the same for every axis.
    pub rows: u64,
    /// Sum of the actual values, per axis.
    pub sum: [f64; AXES],
    /// Sum of their squares, per axis.
    pub sum_sq: [f64; AXES],
    /// Sum of squared forecast errors, per axis.
    pub ss_res: [f64; AXES],
}

/// R^2 overall (the mean of the axes) and per axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct R2Score {
    /// Uniform average over the axes.
    pub overall: f64,
    /// Per axis (accel x, y, z, gyro x, y, z).
    pub per_axis: [f64; AXES],
    /// Forecast steps scored.
    pub rows: u64,
}

impl R2Stats {
    /// The statistics of one trial's completed forecasts.
    pub fn of_trial(trace: &TickTrace, trial: &Trial, model: &ModelFile) -> R2Stats {
        let n = &model.normalisation;
        let output_len = model.architecture.output_len;
        let normalised: Vec<[f64; AXES]> = trial
            .samples()
            .iter()
            .map(|s| std::array::from_fn(|a| (f64::from(s[a]) - n.mean[a]) / n.std[a]))
            .collect();
        let mut stats = R2Stats::default();
        for residual in trace.residuals.iter().flatten() {
            // Sequence numbers are sample indices in an offline run (see run_trial).
            let last = residual.completed_seq as usize;
            let Some(first) = (last + 1).checked_sub(output_len) else {
                continue;
            };
            if last >= normalised.len() || residual.mse.iter().any(|m| !m.is_finite()) {
                continue;
            }
            stats.rows += output_len as u64;
            for y in &normalised[first..=last] {
                for ((sum, sum_sq), &v) in stats.sum.iter_mut().zip(&mut stats.sum_sq).zip(y) {
                    *sum += v;
                    *sum_sq += v * v;
                }
            }
            for a in 0..AXES {
                stats.ss_res[a] += f64::from(residual.mse[a]) * output_len as f64;
            }
        }
        stats
    }

    /// Pools two sets of statistics.
    pub fn merge(mut self, other: &R2Stats) -> R2Stats {
        self.rows += other.rows;
        for a in 0..AXES {
            self.sum[a] += other.sum[a];
            self.sum_sq[a] += other.sum_sq[a];
            self.ss_res[a] += other.ss_res[a];
        }
        self
    }

    /// The score, `None` with no forecast. An axis without variance scores 1 if forecast
    /// exactly and 0 otherwise (scikit-learn's `force_finite`).
    pub fn score(&self) -> Option<R2Score> {
        if self.rows == 0 {
            return None;
        }
        let rows = self.rows as f64;
        let per_axis: [f64; AXES] = std::array::from_fn(|a| {
            let ss_tot = (self.sum_sq[a] - self.sum[a] * self.sum[a] / rows).max(0.0);
            if ss_tot > 0.0 {
                1.0 - self.ss_res[a] / ss_tot
            } else if self.ss_res[a] == 0.0 {
                1.0
            } else {
                0.0
            }
        });
        Some(R2Score {
            overall: per_axis.iter().sum::<f64>() / AXES as f64,
            per_axis,
            rows: self.rows,
        })
    }
}
