//! The report's PNG figures, after the paper's: per trial, the six IMU axes with a red dot
//! on every sample whose completed forecast's MSE (Figure 7) or MAE (Figure 8) on that axis
//! exceeds its threshold, label intervals shaded and the shipped level drawn beneath; and over
//! all trials, the distributions of per-axis MSE and MAE on normal driving with their
//! thresholds (Figure 6); and the stop curve of the tilt-based rules (`--stop-curve`).

use std::path::Path;

use plotters::prelude::*;
use tipguard_evaluate::{CURVE_DETECTORS, CurvePoint, EpisodeLead, TickTrace};
use tipguard_plot::{PlotError, ensure_font};
use tipguard_rover_sim::label_shade;
use tipguard_trials::{Events, IMU_AXIS_NAMES, Trial};
use tipguard_wire::AXES;
use tipguard_wire::Level;

/// Which forecast error a figure shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Mean squared error (the paper's Figure 7).
    Mse,
    /// Mean absolute error (the paper's Figure 8).
    Mae,
}

impl ErrorKind {
    pub fn name(self) -> &'static str {
        match self {
            ErrorKind::Mse => "MSE",
            ErrorKind::Mae => "MAE",
        }
    }
}

fn err(path: &Path, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

/// The trial's axes with exceedance dots and, in a seventh panel, the shipped level.
pub fn exceedances(
    trial: &Trial,
    trace: &TickTrace,
    levels: &[Level],
    thresholds: &[f32; AXES],
    kind: ErrorKind,
    png: &Path,
) -> Result<(), PlotError> {
    ensure_font()?;
    let root = BitMapBackend::new(png, (1400, 1400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(png, e))?;
    let title = format!(
        "{}: red dots where the forecast {} exceeds its threshold; bottom: tipguard's level",
        trial.meta().name,
        kind.name()
    );
    let root = root
        .titled(&title, ("sans-serif", 20))
        .map_err(|e| err(png, e))?;
    let t = trial.elapsed_s();
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    let events = Events::from_trial(trial);
    let panels = root.split_evenly((7, 1));
    for (axis, panel) in panels.iter().take(AXES).enumerate() {
        let ys: Vec<f64> = trial.samples().iter().map(|s| f64::from(s[axis])).collect();
        let (lo, hi) = ys
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &y| (a.min(y), b.max(y)));
        let pad = ((hi - lo) * 0.05).max(1e-3);
        let (lo, hi) = (lo - pad, hi + pad);
        let mut chart = ChartBuilder::on(panel)
            .margin(4)
            .x_label_area_size(16)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(|e| err(png, e))?;
        chart
            .configure_mesh()
            .y_desc(IMU_AXIS_NAMES[axis])
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(png, e))?;
        if let Some(ev) = &events {
            for iv in &ev.intervals {
                if let Some(c) = label_shade(iv.label) {
                    let (a, b) = (t[iv.start], t[iv.end - 1]);
                    chart
                        .draw_series(std::iter::once(Rectangle::new(
                            [(a, lo), (b, hi)],
                            c.filled(),
                        )))
                        .map_err(|e| err(png, e))?;
                }
            }
        }
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(ys.iter().copied()),
                RGBColor(31, 119, 180),
            ))
            .map_err(|e| err(png, e))?;
        let dots = trace.residuals.iter().enumerate().filter_map(|(i, r)| {
            let r = r.as_ref()?;
            let e = match kind {
                ErrorKind::Mse => r.mse[axis],
                ErrorKind::Mae => r.mae[axis],
            };
            (e.is_nan() || e > thresholds[axis])
                .then(|| Circle::new((t[i], ys[i]), 2, RED.filled()))
        });
        chart.draw_series(dots).map_err(|e| err(png, e))?;
    }
    let mut chart = ChartBuilder::on(&panels[AXES])
        .margin(4)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, -0.2f64..3.2)
        .map_err(|e| err(png, e))?;
    chart
        .configure_mesh()
        .y_desc("level")
        .x_desc("time [s]")
        .y_labels(4)
        .y_label_formatter(&|v| match v.round() as i64 {
            0 => "nominal".into(),
            1 => "warning".into(),
            2 => "slow".into(),
            3 => "stop".into(),
            _ => String::new(),
        })
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| err(png, e))?;
    chart
        .draw_series(LineSeries::new(
            t.iter()
                .copied()
                .zip(levels.iter().map(|&l| l as u8 as f64)),
            BLACK.stroke_width(2),
        ))
        .map_err(|e| err(png, e))?;
    root.present().map_err(|e| err(png, e))
}

/// Histograms of log10 of each axis's error over normal-driving forecasts, with the
/// threshold as a red line.
pub fn distributions(
    errors: &[[f32; AXES]],
    thresholds: &[f32; AXES],
    kind: ErrorKind,
    png: &Path,
) -> Result<(), PlotError> {
    ensure_font()?;
    let root = BitMapBackend::new(png, (1400, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(png, e))?;
    let title = format!(
        "Forecast {} per axis on normal driving ({} forecasts), log10; red: threshold",
        kind.name(),
        errors.len()
    );
    let root = root
        .titled(&title, ("sans-serif", 20))
        .map_err(|e| err(png, e))?;
    const BINS: usize = 60;
    let (lo, hi) = (-6.0f64, 2.0f64);
    for (axis, panel) in root.split_evenly((2, 3)).iter().enumerate() {
        let mut counts = [0u32; BINS];
        for e in errors {
            let v = f64::from(e[axis]).max(1e-12).log10();
            if v.is_finite() {
                let b =
                    (((v - lo) / (hi - lo)) * BINS as f64).clamp(0.0, BINS as f64 - 1.0) as usize;
                counts[b] += 1;
            }
        }
        let top = f64::from(counts.iter().copied().max().unwrap_or(1).max(1)) * 1.1;
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .caption(IMU_AXIS_NAMES[axis], ("sans-serif", 16))
            .build_cartesian_2d(lo..hi, 0.0..top)
            .map_err(|e| err(png, e))?;
        chart
            .configure_mesh()
            .x_desc(format!("log10 {}", kind.name()))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(png, e))?;
        let width = (hi - lo) / BINS as f64;
        chart
            .draw_series(counts.iter().enumerate().map(|(b, &c)| {
                let x = lo + b as f64 * width;
                Rectangle::new(
                    [(x, 0.0), (x + width, f64::from(c))],
                    RGBColor(31, 119, 180).filled(),
                )
            }))
            .map_err(|e| err(png, e))?;
        let x = f64::from(thresholds[axis]).log10();
        chart
            .draw_series(LineSeries::new([(x, 0.0), (x, top)], RED.stroke_width(2)))
            .map_err(|e| err(png, e))?;
    }
    root.present().map_err(|e| err(png, e))
}

/// The paper's Figure 5: each axis's actual samples (normalised) and the forecast of them
/// made `lead` samples earlier (1 = the first step of each forecast), from the forecaster the
/// supervisor runs.
pub fn forecast_vs_actual(
    trial: &Trial,
    model: &tipguard_lstm_kernel::ModelFile,
    lead: usize,
    png: &Path,
) -> Result<(), PlotError> {
    ensure_font()?;
    let a = model.architecture;
    let lead = lead.clamp(1, a.output_len);
    let n = &model.normalisation;
    let normal = |s: &[f32; AXES]| -> [f64; AXES] {
        std::array::from_fn(|k| (f64::from(s[k]) - n.mean[k]) / n.std[k])
    };
    let samples = trial.samples();
    let mut forecast: Vec<Option<[f64; AXES]>> = vec![None; samples.len()];
    if let Ok(mut f) = tipguard_lstm_kernel::Forecaster::new(model) {
        for (t, s) in samples.iter().enumerate() {
            if f.push(s).is_err() {
                break;
            }
            if let (Ok(y), true) = (f.forecast(), t + lead < samples.len()) {
                let row = &y[(lead - 1) * AXES..lead * AXES];
                forecast[t + lead] = Some(std::array::from_fn(|k| f64::from(row[k])));
            }
        }
    }
    let root = BitMapBackend::new(png, (1400, 1200)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(png, e))?;
    let title = format!(
        "{}: actual (blue) and forecast {lead} sample(s) ahead (orange), normalised units",
        trial.meta().name
    );
    let root = root
        .titled(&title, ("sans-serif", 20))
        .map_err(|e| err(png, e))?;
    let t = trial.elapsed_s();
    let t_end = t.last().copied().unwrap_or(1.0).max(1e-3);
    for (axis, panel) in root.split_evenly((AXES, 1)).iter().enumerate() {
        let actual: Vec<f64> = samples.iter().map(|s| normal(s)[axis]).collect();
        let (lo, hi) = actual
            .iter()
            .fold((f64::MAX, f64::MIN), |(x, y), &v| (x.min(v), y.max(v)));
        let pad = ((hi - lo) * 0.1).max(1e-3);
        let mut chart = ChartBuilder::on(panel)
            .margin(4)
            .x_label_area_size(16)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(|e| err(png, e))?;
        chart
            .configure_mesh()
            .y_desc(IMU_AXIS_NAMES[axis])
            .light_line_style(WHITE.mix(0.0))
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(|e| err(png, e))?;
        chart
            .draw_series(LineSeries::new(
                t.iter().copied().zip(actual.iter().copied()),
                RGBColor(31, 119, 180),
            ))
            .map_err(|e| err(png, e))?;
        let predicted = t
            .iter()
            .zip(&forecast)
            .filter_map(|(&x, f)| f.map(|f| (x, f[axis].clamp(lo - pad, hi + pad))));
        chart
            .draw_series(LineSeries::new(predicted, RGBColor(255, 127, 14)))
            .map_err(|e| err(png, e))?;
    }
    root.present().map_err(|e| err(png, e))
}

/// The stop curve: each tilt-based rule's median EmergencyStop lead time against its false
/// stops per hour, one line per detector through its swept margins (labelled in degrees).
pub fn stop_curve(points: &[CurvePoint], png: &Path) -> Result<(), PlotError> {
    ensure_font()?;
    let root = BitMapBackend::new(png, (1100, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(png, e))?;
    let episodes = points.first().map_or(0, |p| p.episodes);
    let title = format!(
        "EmergencyStop: median lead time against false stops per hour ({episodes} risk episodes; labels: stop margin, deg)"
    );
    let root = root
        .titled(&title, ("sans-serif", 18))
        .map_err(|e| err(png, e))?;
    let x_max = points
        .iter()
        .map(|p| p.false_stops_per_hour)
        .fold(1.0, f64::max)
        * 1.08;
    let y_max = points
        .iter()
        .filter_map(|p| p.median_lead_s)
        .fold(1.0, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.02 * x_max..x_max, 0.0..y_max)
        .map_err(|e| err(png, e))?;
    chart
        .configure_mesh()
        .x_desc("false stops per hour of normal driving")
        .y_desc("median stop lead time, s")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(png, e))?;
    let colours = [
        RGBColor(214, 39, 40),
        RGBColor(255, 127, 14),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
    ];
    for (detector, colour) in CURVE_DETECTORS.iter().zip(colours) {
        let line: Vec<(f64, f64, f64, usize)> = points
            .iter()
            .filter(|p| p.detector == *detector)
            .filter_map(|p| {
                p.median_lead_s
                    .map(|l| (p.false_stops_per_hour, l, p.margin_deg, p.detected))
            })
            .collect();
        // The shipped line is drawn widest and first: where it equals its tilt guard alone it
        // still shows beneath.
        let width = if *detector == "tipguard" { 6 } else { 2 };
        chart
            .draw_series(LineSeries::new(
                line.iter().map(|&(x, y, _, _)| (x, y)),
                colour.stroke_width(width),
            ))
            .map_err(|e| err(png, e))?
            .label(*detector)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(line.iter().map(|&(x, y, m, detected)| {
                // A hollow marker where the rule missed an episode.
                let style = if detected == episodes {
                    colour.filled()
                } else {
                    colour.stroke_width(2)
                };
                EmptyElement::at((x, y))
                    + Circle::new((0, 0), 4, style)
                    + Text::new(format!("{m:.0}"), (6, -14), ("sans-serif", 12))
            }))
            .map_err(|e| err(png, e))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::LowerRight)
        .draw()
        .map_err(|e| err(png, e))?;
    root.present().map_err(|e| err(png, e))
}

/// The closed loop's risk episodes: each stop's lead needed (actuation delay and braking at
/// its speed) against the lead it had before the moment of most danger without a supervisor,
/// one marker per episode and detector (filled: the rover stayed up; a cross: it tipped). Above
/// the diagonal a stop had the lead it needed.
pub fn episode_leads(leads: &[EpisodeLead], png: &Path) -> Result<(), PlotError> {
    ensure_font()?;
    let root = BitMapBackend::new(png, (1100, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(png, e))?;
    let root = root
        .titled(
            &format!(
                "Closed loop: lead each stop had against the lead it needed ({} stops; cross: tipped)",
                leads.len()
            ),
            ("sans-serif", 18),
        )
        .map_err(|e| err(png, e))?;
    let needed_max = leads
        .iter()
        .map(|l| f64::from(l.required_lead_s))
        .fold(0.5, f64::max)
        * 1.1;
    let (had_min, had_max) = leads.iter().fold((-0.5f64, 1.0f64), |(lo, hi), l| {
        let had = f64::from(l.achieved_lead_s);
        (lo.min(had), hi.max(had))
    });
    let mut chart = ChartBuilder::on(&root)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..needed_max, had_min * 1.1..had_max * 1.1)
        .map_err(|e| err(png, e))?;
    chart
        .configure_mesh()
        .x_desc("lead needed, s (actuation delay + braking at the speed of the stop)")
        .y_desc("lead had before the moment of most danger, s")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(png, e))?;
    chart
        .draw_series(LineSeries::new(
            [(0.0, 0.0), (needed_max, needed_max)],
            BLACK.mix(0.4),
        ))
        .map_err(|e| err(png, e))?
        .label("had = needed")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.4)));
    // The shipped detector is drawn last and largest: where another detector's stop is the
    // same (the tilt guard alone often is), tipguard's still shows.
    let mut detectors: Vec<&str> = leads.iter().map(|l| l.detector.as_str()).collect();
    detectors.sort_unstable_by_key(|d| (*d == "tipguard", *d));
    detectors.dedup();
    for (i, detector) in detectors.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let size = if *detector == "tipguard" { 8 } else { 5 };
        let mine: Vec<&EpisodeLead> = leads.iter().filter(|l| l.detector == *detector).collect();
        chart
            .draw_series(mine.iter().map(|l| {
                let at = (f64::from(l.required_lead_s), f64::from(l.achieved_lead_s));
                let marker: DynElement<_, _> = if l.tipped {
                    Cross::new(at, size + 1, colour.stroke_width(2)).into_dyn()
                } else {
                    Circle::new(at, size, colour.filled()).into_dyn()
                };
                marker
            }))
            .map_err(|e| err(png, e))?
            .label(*detector)
            .legend(move |(x, y)| Circle::new((x + 10, y), size, colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(png, e))?;
    root.present().map_err(|e| err(png, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_episode_lead_figure_draws_every_detectors_stops_and_an_empty_run() {
        let dir = std::env::temp_dir().join(format!("tipguard-leads-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lead = |detector: &str, needed: f32, had: f32, tipped: bool| EpisodeLead {
            scenario: "tip_over_cross_slope".into(),
            seed: 1001,
            detector: detector.into(),
            required_lead_s: needed,
            achieved_lead_s: had,
            tipped,
        };
        let leads = [
            lead("tipguard", 0.3, 2.9, false),
            lead("tipguard", 0.4, -0.2, true),
            lead("oracle", 0.3, 3.1, false),
        ];
        for (name, leads) in [("some.png", &leads[..]), ("none.png", &[][..])] {
            let png = dir.join(name);
            episode_leads(leads, &png).unwrap();
            let bytes = std::fs::read(&png).unwrap();
            assert!(bytes.starts_with(b"\x89PNG"), "{name} is a PNG");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
