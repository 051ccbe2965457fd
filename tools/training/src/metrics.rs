//! Forecast quality: R^2 as scikit-learn's `r2_score` computes it, and per-axis MSE/MAE.

/// Coefficient of determination, overall and per axis.
#[derive(Debug, Clone, PartialEq)]
pub struct R2 {
    /// The uniform average of the per-axis scores (scikit-learn's default
    /// `multioutput="uniform_average"`).
    pub overall: f64,
    /// One score per axis (`multioutput="raw_values"`).
    pub per_axis: Vec<f64>,
}

/// `sklearn.metrics.r2_score(y_true, y_pred)` on a `rows x outputs` matrix given row-major.
///
/// For each output column: `1 - sum((y - p)^2) / sum((y - mean(y))^2)`; a column with zero
/// variance scores 1 if it is predicted exactly and 0 otherwise (scikit-learn's
/// `force_finite=True`); the overall score is the plain mean over columns. Sums run in f64.
///
/// How tipguard flattens forecasts: every forecast is `output_len x F`; each forecast *step*
/// is one row and each axis one output, so `rows = windows * output_len`, `outputs = F`
/// (in NumPy: `r2_score(y.reshape(-1, F), p.reshape(-1, F))`). The per-axis scores are the
/// columns of that matrix. (Flattening each window into one row of `output_len * F`
/// columns instead averages over 30 columns, one per horizon step and axis; with a short
/// horizon the two differ in the third decimal; `r2_score_wide` gives it.)
///
/// # Panics
/// If the slices differ in length or are not a whole number of rows.
pub fn r2_score(y_true: &[f32], y_pred: &[f32], outputs: usize) -> R2 {
    assert_eq!(
        y_true.len(),
        y_pred.len(),
        "y_true and y_pred differ in length"
    );
    assert!(
        outputs > 0 && y_true.len().is_multiple_of(outputs),
        "not a whole number of rows"
    );
    let rows = y_true.len() / outputs;
    let mut mean = vec![0.0f64; outputs];
    for r in y_true.chunks_exact(outputs) {
        for (m, y) in mean.iter_mut().zip(r) {
            *m += f64::from(*y);
        }
    }
    for m in &mut mean {
        *m /= rows as f64;
    }
    let mut num = vec![0.0f64; outputs];
    let mut den = vec![0.0f64; outputs];
    for (rt, rp) in y_true
        .chunks_exact(outputs)
        .zip(y_pred.chunks_exact(outputs))
    {
        for k in 0..outputs {
            let (y, p) = (f64::from(rt[k]), f64::from(rp[k]));
            num[k] += (y - p) * (y - p);
            den[k] += (y - mean[k]) * (y - mean[k]);
        }
    }
    let per_axis: Vec<f64> = num
        .iter()
        .zip(&den)
        .map(|(&n, &d)| {
            if d != 0.0 {
                1.0 - n / d
            } else if n == 0.0 {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    R2 {
        overall: per_axis.iter().sum::<f64>() / outputs as f64,
        per_axis,
    }
}

/// R^2 with each forecast flattened into one row of `output_len * F` outputs
/// (`r2_score(y.reshape(n, -1), p.reshape(n, -1))`), the uniform average over those columns.
pub fn r2_score_wide(y_true: &[f32], y_pred: &[f32], output_len: usize, features: usize) -> f64 {
    r2_score(y_true, y_pred, output_len * features).overall
}

/// Per-axis error of a set of forecasts against their targets, normalised units.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisErrors {
    /// Mean squared error per axis over every forecast step.
    pub mse: Vec<f64>,
    /// Mean absolute error per axis over every forecast step.
    pub mae: Vec<f64>,
}

/// MSE and MAE per axis of forecasts (`rows x features`, row-major) against targets.
pub fn axis_errors(y_true: &[f32], y_pred: &[f32], features: usize) -> AxisErrors {
    let rows = (y_true.len() / features).max(1) as f64;
    let mut mse = vec![0.0; features];
    let mut mae = vec![0.0; features];
    for (rt, rp) in y_true
        .chunks_exact(features)
        .zip(y_pred.chunks_exact(features))
    {
        for k in 0..features {
            let e = f64::from(rt[k]) - f64::from(rp[k]);
            mse[k] += e * e;
            mae[k] += e.abs();
        }
    }
    mse.iter_mut()
        .chain(mae.iter_mut())
        .for_each(|x| *x /= rows);
    AxisErrors { mse, mae }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_mean_and_constant_columns_follow_scikit_learn() {
        // Column 0 predicted exactly, column 1 by its mean, column 2 constant and exact,
        // column 3 constant and missed.
        let y = [1.0, 1.0, 5.0, 2.0, 2.0, 3.0, 5.0, 2.0, 3.0, 5.0, 5.0, 2.0];
        let p = [1.0, 3.0, 5.0, 1.0, 2.0, 3.0, 5.0, 1.0, 3.0, 3.0, 5.0, 1.0];
        let r = r2_score(&y, &p, 4);
        assert_eq!(r.per_axis, vec![1.0, 0.0, 1.0, 0.0]);
        assert_eq!(r.overall, 0.5);
    }

    #[test]
    fn matches_the_closed_form_on_one_column() {
        // sklearn.metrics.r2_score([3, -0.5, 2, 7], [2.5, 0.0, 2, 8]) = 0.9486081370449679
        let r = r2_score(&[3.0, -0.5, 2.0, 7.0], &[2.5, 0.0, 2.0, 8.0], 1);
        assert!((r.overall - 0.948_608_137_044_967_9).abs() < 1e-15);
    }

    #[test]
    fn axis_errors_average_over_rows() {
        let e = axis_errors(&[0.0, 0.0, 1.0, 1.0], &[1.0, 0.0, 1.0, 3.0], 2);
        assert_eq!(e.mse, vec![0.5, 2.0]);
        assert_eq!(e.mae, vec![0.5, 1.0]);
    }
}
