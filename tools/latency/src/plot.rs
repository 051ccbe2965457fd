//! The PNG of the latency distributions: one panel per rate and load, the percentile
//! distribution of every transport and wake mode in it (HdrHistogram's usual plot: latency
//! against percentile, the percentile axis stretched towards the tail).

use std::path::Path;

use plotters::prelude::*;
use tipguard_plot::{PlotError, ensure_font};

use crate::orchestrate::CaseResult;
use crate::{Transport, Wake};

/// Colour of a series.
fn colour(transport: Transport, wake: Wake) -> RGBColor {
    match (transport, wake) {
        (Transport::Iceoryx2, Wake::BusyPoll) => RGBColor(44, 160, 44),
        (Transport::Iceoryx2, Wake::Event) => RGBColor(31, 119, 180),
        (Transport::Udp, Wake::BusyPoll) => RGBColor(214, 39, 40),
        (Transport::Udp, Wake::Event) => RGBColor(255, 127, 14),
    }
}

/// Points (x, latency in us) of a run's distribution, x = -log10(1 - quantile) (0 is the
/// minimum, 2 is p99, 3 is p99.9), ending with the maximum at x = log10(count).
pub fn distribution(result: &CaseResult) -> Vec<(f64, f64)> {
    let h = &result.latencies.histogram;
    if h.is_empty() {
        return Vec::new();
    }
    let end = (h.len() as f64).log10();
    let mut points: Vec<(f64, f64)> = (0..)
        .map(|i| f64::from(i) * 0.05)
        .take_while(|&x| x < end)
        .map(|x| {
            let q = 1.0 - 10f64.powf(-x);
            (x, h.value_at_quantile(q) as f64 / 1000.0)
        })
        .collect();
    points.push((end.max(0.05), h.max() as f64 / 1000.0));
    points
}

/// `x` = -log10(1 - q) as a percentile: 0 -> "0%", 2 -> "99%", 3 -> "99.9%".
fn percentile_label(x: f64) -> String {
    let n = x.round().max(0.0) as usize;
    if n == 0 {
        return "0%".to_owned();
    }
    let percent = 100.0 * (1.0 - 10f64.powi(-(n as i32)));
    format!("{percent:.*}%", n.saturating_sub(2))
}

/// A latency axis label (us): whole numbers from 1 up, one decimal below.
fn latency_label(us: f64) -> String {
    if us >= 1.0 {
        format!("{us:.0}")
    } else {
        format!("{us:.1}")
    }
}

/// Draws every result, grouped into panels by (rate, load, length), to `png`.
///
/// # Errors
/// [`PlotError::NoFont`] without a TrueType font, [`PlotError::Draw`].
pub fn plot_distributions(results: &[CaseResult], png: &Path) -> Result<(), PlotError> {
    ensure_font()?;
    let draw_err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: png.to_owned(),
        message: e.to_string(),
    };
    let mut panels: Vec<(bool, f64, u32)> = Vec::new();
    for r in results {
        let key = (r.case.hog, r.case.seconds, r.case.rate_hz);
        if !panels.contains(&key) {
            panels.push(key);
        }
    }
    // The default-length runs first (idle, then loaded), each by rate; longer runs after.
    panels.sort_by(|a, b| {
        (a.1, a.0, a.2)
            .partial_cmp(&(b.1, b.0, b.2))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let root =
        BitMapBackend::new(png, (600 * cols as u32, 420 * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let root = root
        .titled(
            "IMU sample published -> SafetyCommand received (end to end, log scale)",
            ("sans-serif", 24),
        )
        .map_err(|e| draw_err(&e))?;
    let areas = root.split_evenly((rows, cols));
    for (&(hog, seconds, rate_hz), area) in panels.iter().zip(areas.iter()) {
        let mine: Vec<(&CaseResult, Vec<(f64, f64)>)> = results
            .iter()
            .filter(|r| r.case.hog == hog && r.case.seconds == seconds && r.case.rate_hz == rate_hz)
            .map(|r| (r, distribution(r)))
            .filter(|(_, d)| !d.is_empty())
            .collect();
        let x_end = mine
            .iter()
            .flat_map(|(_, d)| d.iter().map(|p| p.0))
            .fold(1.0f64, f64::max)
            .ceil();
        let (lo, hi) = mine
            .iter()
            .flat_map(|(_, d)| d.iter().map(|p| p.1))
            .fold((f64::MAX, f64::MIN), |(a, b), y| (a.min(y), b.max(y)));
        let (lo, hi) = if lo <= hi {
            ((lo / 1.5).max(0.1), hi * 1.5)
        } else {
            (1.0, 10.0)
        };
        let caption = format!(
            "{} Hz, {} s, other CPU {}",
            rate_hz,
            seconds,
            if hog { "with a CPU hog" } else { "idle" }
        );
        let mut chart = ChartBuilder::on(area)
            .caption(caption, ("sans-serif", 18))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(0.0..x_end, (lo..hi).log_scale())
            .map_err(|e| draw_err(&e))?;
        chart
            .configure_mesh()
            .x_desc("percentile")
            .y_desc("latency [us]")
            .x_labels(x_end as usize + 1)
            .x_label_formatter(&|x| percentile_label(*x))
            .y_label_formatter(&|y| latency_label(*y))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| draw_err(&e))?;
        for (r, points) in mine {
            let c = colour(r.case.transport, r.case.wake);
            let p50 = r.latencies.quantile_ns(0.5).unwrap_or(0) as f64 / 1000.0;
            chart
                .draw_series(LineSeries::new(points, c.stroke_width(2)))
                .map_err(|e| draw_err(&e))?
                .label(format!(
                    "{} {} (p50 {p50:.1} us)",
                    r.case.transport.name(),
                    r.case.wake.name()
                ))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.3))
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(|e| draw_err(&e))?;
    }
    root.present().map_err(|e| draw_err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_percentile_axis_reads_as_nines() {
        let labels: Vec<String> = (0..=6).map(|x| percentile_label(f64::from(x))).collect();
        assert_eq!(
            labels,
            ["0%", "90%", "99%", "99.9%", "99.99%", "99.999%", "99.9999%"]
        );
        assert_eq!(latency_label(12.34), "12");
        assert_eq!(latency_label(0.25), "0.2");
    }
}
