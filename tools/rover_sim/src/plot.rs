//! A picture of a trial, like the paper's Figure 2: the six IMU axes over time, one panel
//! each, with the label intervals shaded.

use std::path::Path;

use plotters::prelude::*;
use tipguard_plot::PlotError;
use tipguard_plot::ensure_font;
use tipguard_trials::{Events, IMU_AXIS_NAMES, Label, Trial};

/// Shading of a label interval (none for `normal`).
/// The shading of a label interval in the trial figures (none for normal driving): slip
/// orange, tip-over risk red, tipped over grey.
pub fn label_shade(label: Label) -> Option<RGBAColor> {
    match label {
        Label::Normal => None,
        Label::Slip => Some(RGBColor(255, 165, 0).mix(0.25)),
        Label::TipOverRisk => Some(RGBColor(220, 20, 60).mix(0.22)),
        Label::TippedOver => Some(RGBColor(60, 60, 60).mix(0.35)),
    }
}

/// Draws `trial` to a PNG of `width_px` x `height_px` (1600 x 1500 is a good size): six
/// panels (ax, ay, az in m/s^2; gx, gy, gz in rad/s) against time in s, label intervals
/// shaded (slip orange, tip-over risk red, tipped over grey), the point of no return marked
/// with a vertical line.
pub fn plot_trial(
    trial: &Trial,
    png: impl AsRef<Path>,
    width_px: u32,
    height_px: u32,
) -> Result<(), PlotError> {
    ensure_font()?;
    let path = png.as_ref();
    let draw_err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    };
    let root = BitMapBackend::new(path, (width_px, height_px)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let rate = trial.sample_rate().hz();
    let title = format!(
        "{}  ({} samples, {:.0} Hz; shaded: slip orange, tip-over risk red, tipped over grey)",
        trial.meta().name,
        trial.len(),
        rate
    );
    let root = root
        .titled(&title, ("sans-serif", 22))
        .map_err(|e| draw_err(&e))?;
    let t = trial.elapsed_s();
    let t_end = *t.last().expect("a trial has samples");
    let events = Events::from_trial(trial);
    let panels = root.split_evenly((6, 1));
    for (axis, panel) in panels.iter().enumerate() {
        let ys: Vec<f64> = trial.samples().iter().map(|s| f64::from(s[axis])).collect();
        let (lo, hi) = ys
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let (lo, hi) = (lo - pad, hi + pad);
        let unit = if axis < 3 { "m/s^2" } else { "rad/s" };
        let mut chart = ChartBuilder::on(panel)
            .margin(6)
            .x_label_area_size(if axis == 5 { 36 } else { 18 })
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(|e| draw_err(&e))?;
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(format!("{} [{unit}]", IMU_AXIS_NAMES[axis]))
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 14));
        if axis == 5 {
            mesh.x_desc("time [s]");
        }
        mesh.draw().map_err(|e| draw_err(&e))?;
        if let Some(ev) = &events {
            for iv in &ev.intervals {
                if let Some(c) = label_shade(iv.label) {
                    let (a, b) = (t[iv.start], t[iv.end - 1] + 1.0 / rate);
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(a, lo), (b, hi)],
                            c.filled(),
                        )))
                        .map_err(|e| draw_err(&e))?;
                }
            }
            if let Some(p) = ev.point_of_no_return {
                let x = t[p.index];
                chart
                    .draw_series(LineSeries::new([(x, lo), (x, hi)], BLACK.stroke_width(2)))
                    .map_err(|e| draw_err(&e))?;
            }
        }
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                RGBColor(31, 119, 180).stroke_width(1),
            ))
            .map_err(|e| draw_err(&e))?;
    }
    root.present().map_err(|e| draw_err(&e))?;
    Ok(())
}
