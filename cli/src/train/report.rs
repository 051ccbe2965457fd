//! The training report: `loss.png` (loss curves), `errors.png` (the per-axis error
//! distributions with their thresholds, the paper's Figure 6), `forecast.png` (forecast
//! against actual on a test trial, the paper's Figure 5), and `summary.json`.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use tipguard_training::pipeline::{Outcome, forecast_trace};
use tipguard_trials::IMU_AXIS_NAMES;

/// Samples of the test trial drawn in `forecast.png` (20 s at 100 Hz).
const TRACE_SAMPLES: usize = 2000;
/// Histogram bins per panel of `errors.png`.
const BINS: usize = 60;

/// Why a figure could not be drawn: the project's one figure error.
use tipguard_plot::PlotError;

/// The project's one font loader (`TIPGUARD_FONT`, then the usual system paths).
pub(crate) fn font() -> Result<(), PlotError> {
    tipguard_plot::ensure_font()
}

/// What a figure's drawing code returns (plotters' errors are of several types).
pub(crate) type DrawResult<T> = Result<T, Box<dyn std::error::Error>>;

/// A figure's drawing result, its error naming the PNG.
pub(crate) fn wrap(path: PathBuf, r: DrawResult<()>) -> Result<(), PlotError> {
    r.map_err(|e| PlotError::Draw {
        path,
        message: e.to_string(),
    })
}

/// Draws the three figures into `dir`.
pub fn draw(dir: &Path, o: &Outcome, plot_trial: Option<&str>) -> Result<(), PlotError> {
    font()?;
    let p = dir.join("loss.png");
    wrap(p.clone(), loss(&p, o))?;
    let p = dir.join("errors.png");
    wrap(p.clone(), errors(&p, o))?;
    let p = dir.join("forecast.png");
    wrap(p.clone(), forecast(&p, o, plot_trial))
}

fn loss(path: &Path, o: &Outcome) -> DrawResult<()> {
    let h = &o.trained.history;
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let all = h.iter().flat_map(|e| [e.train_loss, e.val_loss]);
    let lo = all.clone().fold(f64::INFINITY, f64::min).max(1e-6) * 0.8;
    let hi = all.fold(0.0, f64::max) * 1.25;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "loss (MSE, normalised units); best epoch {}",
                o.trained.best_epoch
            ),
            ("sans-serif", 20),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d(1usize..h.len().max(2), (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss")
        .y_label_formatter(&|v| format!("{v:.3}"))
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            h.iter().map(|e| (e.epoch, e.train_loss)),
            &BLUE,
        ))?
        .label("train (during the epoch)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(
            h.iter().map(|e| (e.epoch, e.val_loss)),
            &RED,
        ))?
        .label("validation")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn errors(path: &Path, o: &Outcome) -> DrawResult<()> {
    let th = o
        .model
        .thresholds
        .as_ref()
        .ok_or("model has no thresholds")?;
    let root = BitMapBackend::new(path, (1500, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        &format!(
            "training error distributions ({} forecasts) and thresholds",
            o.calibration.len()
        ),
        ("sans-serif", 22),
    )?;
    let panels = root.split_evenly((2, 6));
    for (i, area) in panels.iter().enumerate() {
        let (kind, axis) = (i / 6, i % 6);
        let (values, t) = if kind == 0 {
            (&o.calibration.mse[axis], th.mse[axis])
        } else {
            (&o.calibration.mae[axis], th.mae[axis])
        };
        let name = if kind == 0 { "MSE" } else { "MAE" };
        let top = tipguard_training::calibrate::quantile(values, 0.999).max(t) * 1.3;
        let top = if top > 0.0 { top } else { 1.0 };
        let mut counts = vec![0usize; BINS];
        for &v in values {
            let b = ((f64::from(v) / top) * BINS as f64) as usize;
            counts[b.min(BINS - 1)] += 1;
        }
        let max = *counts.iter().max().unwrap_or(&1) as f64;
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{name} {}", IMU_AXIS_NAMES[axis]),
                ("sans-serif", 16),
            )
            .margin(6)
            .x_label_area_size(25)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..top, 0.0..max * 1.05)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(3)
            .y_labels(3)
            .x_label_formatter(&|v| format!("{v:.2}"))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        let w = top / BINS as f64;
        chart.draw_series(counts.iter().enumerate().map(|(b, &c)| {
            Rectangle::new(
                [(b as f64 * w, 0.0), ((b + 1) as f64 * w, c as f64)],
                BLUE.mix(0.6).filled(),
            )
        }))?;
        chart.draw_series(LineSeries::new(
            [(t, 0.0), (t, max * 1.05)],
            RED.stroke_width(2),
        ))?;
    }
    root.present()?;
    Ok(())
}

fn forecast(path: &Path, o: &Outcome, plot_trial: Option<&str>) -> DrawResult<()> {
    let test = &o.splits.test;
    let file = plot_trial
        .and_then(|s| test.iter().find(|f| f.path.to_string_lossy().contains(s)))
        .or_else(|| test.first())
        .ok_or("no test trial")?;
    let ahead = o.model.architecture.output_len;
    let (actual, predicted) = forecast_trace(&o.model, &file.trial, ahead);
    let n = actual.len().min(TRACE_SAMPLES);
    let stamps = file.trial.stamps_ns();
    let t = |i: usize| (stamps[i] - stamps[0]) as f64 * 1e-9;
    let root = BitMapBackend::new(path, (1400, 1100)).into_drawing_area();
    root.fill(&WHITE)?;
    let name = file
        .path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let root = root.titled(
        &format!("{name}: actual (black) and forecast {ahead} samples ahead (red), normalised"),
        ("sans-serif", 22),
    )?;
    for (axis, area) in root.split_evenly((6, 1)).iter().enumerate() {
        let ys = actual[..n]
            .iter()
            .map(|s| s[axis])
            .chain(predicted[..n].iter().flatten().map(|s| s[axis]));
        let (lo, hi) = ys.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let mut chart = ChartBuilder::on(area)
            .margin(5)
            .x_label_area_size(if axis == 5 { 30 } else { 15 })
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t(n - 1), f64::from(lo - pad)..f64::from(hi + pad))?;
        chart
            .configure_mesh()
            .disable_mesh()
            .y_desc(IMU_AXIS_NAMES[axis])
            .x_desc(if axis == 5 { "time, s" } else { "" })
            .y_labels(3)
            .y_label_formatter(&|v| format!("{v:.1}"))
            .x_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        chart.draw_series(LineSeries::new(
            (0..n).map(|i| (t(i), f64::from(actual[i][axis]))),
            &BLACK,
        ))?;
        chart.draw_series(LineSeries::new(
            (0..n).filter_map(|i| predicted[i].map(|p| (t(i), f64::from(p[axis])))),
            &RED,
        ))?;
    }
    root.present()?;
    Ok(())
}

/// The run as JSON: command, splits, history, test quality, thresholds, timings.
pub fn summary_json(command: &str, o: &Outcome) -> String {
    let names = |fs: &[tipguard_training::data::TrialFile]| -> Vec<String> {
        fs.iter().map(|f| f.path.display().to_string()).collect()
    };
    let th = o.model.thresholds.as_ref();
    let v = serde_json::json!({
        "command": command,
        "architecture": {
            "hidden": o.model.architecture.hidden,
            "input_len": o.model.architecture.input_len,
            "output_len": o.model.architecture.output_len,
            "step": o.windows[0].spec.step,
        },
        "trials": {
            "train": names(&o.splits.train),
            "validation": names(&o.splits.validation),
            "test": names(&o.splits.test),
        },
        "windows": { "train": o.windows[0].len(), "validation": o.windows[1].len(), "test": o.windows[2].len() },
        "history": o.trained.history.iter().map(|e| serde_json::json!({
            "epoch": e.epoch, "train_loss": e.train_loss, "val_loss": e.val_loss,
            "val_r2": e.val_r2, "train_seconds": e.train_seconds, "seconds": e.seconds,
        })).collect::<Vec<_>>(),
        "best_epoch": o.trained.best_epoch,
        "stopped_early": o.trained.stopped_early,
        "test": {
            "windows": o.test.windows,
            "r2": o.test.r2.overall,
            "r2_per_axis": o.test.r2.per_axis,
            "r2_wide": o.test.r2_wide,
            "mse_per_axis": o.test.errors.mse,
            "mae_per_axis": o.test.errors.mae,
        },
        "test_all_windows": {
            "windows": o.test_all.windows,
            "r2": o.test_all.r2.overall,
            "r2_per_axis": o.test_all.r2.per_axis,
        },
        "thresholds": th.map(|t| serde_json::json!({ "mse": t.mse, "mae": t.mae })),
        "calibration_forecasts": o.calibration.len(),
        "seconds": { "data": o.seconds[0], "train": o.seconds[1], "calibrate_and_test": o.seconds[2] },
    });
    serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"
}
