//! Issue 35: the simulator's IMU on normal driving against a real rover's (BorealTC's Husky):
//! per-axis spectra, impact rates and the shipped models' residuals, in a table and a figure,
//! so that a reader can judge how far the simulated detection figures carry over.
//!
//! Three sets of normal driving: the simulated AsguardIV-like rover and the simulated
//! Husky-like rover (`profiles/husky.toml`), both on the held-out normal-driving scenarios
//! (`normal_dataset`, one seed each; the figures choose nothing), and every BorealTC run.
//! For each:
//! - the power spectral density per axis (Welch: 256-sample Hann segments, half overlapping,
//!   each segment's mean removed), summed into bands (0.2 to 1, 1 to 3, 3 to 10, 10 to 50 Hz)
//!   as RMS amplitudes;
//! - impacts a minute: moments where the specific force's magnitude leaves its 1 s running
//!   median by more than 0.3 g (3 m/s^2), at least 0.2 s apart;
//! - the learned detector's score (its largest residual ratio; 1 is its threshold) of the
//!   shipped models through the shipped tick: `models/paper_sim.json` (with
//!   `models/policy_sim.toml`) on the simulated AsguardIV-like rover and on BorealTC,
//!   `models/paper_borealtc.json` (with `models/policy_husky.toml`) on BorealTC and on the
//!   simulated Husky-like rover: its quantiles, and the share of forecasts above 1.
//!
//! `cargo run --release -p tipguard-evaluate --example sim_vs_real -- BOREALTC_DIR OUT.png [THREADS]`

use std::path::Path;

use plotters::prelude::*;
use tipguard_core::{NoClock, Tick};
use tipguard_evaluate::parallel_map;
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{normal_dataset, simulate};
use tipguard_trials::{IMU_AXIS_NAMES, Trial, borealtc_files};
use tipguard_wire::ImuSample;

const SEGMENT: usize = 256;
const BANDS: [(f64, f64); 4] = [(0.2, 1.0), (1.0, 3.0), (3.0, 10.0), (10.0, 50.0)];
const IMPACT_MPS2: f64 = 3.0;

/// A set of trials and what was measured on it.
struct Set {
    name: &'static str,
    trials: Vec<Trial>,
    /// Mean PSD per axis per frequency bin (unit^2 / Hz).
    psd: [Vec<f64>; 6],
    rate_hz: f64,
    minutes: f64,
    impacts: usize,
}

fn welch(trials: &[Trial], rate_hz: f64) -> [Vec<f64>; 6] {
    let window: Vec<f64> = (0..SEGMENT)
        .map(|n| 0.5 - 0.5 * (std::f64::consts::TAU * n as f64 / SEGMENT as f64).cos())
        .collect();
    let power: f64 = window.iter().map(|w| w * w).sum();
    let bins = SEGMENT / 2 + 1;
    let (cos, sin): (Vec<f64>, Vec<f64>) = (0..SEGMENT)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / SEGMENT as f64;
            (a.cos(), a.sin())
        })
        .unzip();
    let mut psd: [Vec<f64>; 6] = std::array::from_fn(|_| vec![0.0; bins]);
    let mut segments = 0usize;
    for t in trials {
        let s = t.samples();
        let mut start = 0;
        while start + SEGMENT <= s.len() {
            segments += 1;
            for (axis, out) in psd.iter_mut().enumerate() {
                let x: Vec<f64> = s[start..start + SEGMENT]
                    .iter()
                    .map(|v| f64::from(v[axis]))
                    .collect();
                let mean = x.iter().sum::<f64>() / SEGMENT as f64;
                let y: Vec<f64> = x.iter().zip(&window).map(|(v, w)| (v - mean) * w).collect();
                for (f, o) in out.iter_mut().enumerate() {
                    let (mut re, mut im) = (0.0, 0.0);
                    for (n, v) in y.iter().enumerate() {
                        let k = (f * n) % SEGMENT;
                        re += v * cos[k];
                        im -= v * sin[k];
                    }
                    let one_sided = if f == 0 || f == SEGMENT / 2 { 1.0 } else { 2.0 };
                    *o += one_sided * (re * re + im * im) / (rate_hz * power);
                }
            }
            start += SEGMENT / 2;
        }
    }
    for out in &mut psd {
        for o in out.iter_mut() {
            *o /= segments.max(1) as f64;
        }
    }
    psd
}

fn impacts(t: &Trial, rate_hz: f64) -> usize {
    let norm: Vec<f64> = t
        .samples()
        .iter()
        .map(|s| f64::from(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt())
        .collect();
    let half = (0.5 * rate_hz) as usize;
    let gap = (0.2 * rate_hz) as usize;
    let mut last: Option<usize> = None;
    let mut count = 0;
    for i in 0..norm.len() {
        let (a, b) = (i.saturating_sub(half), (i + half + 1).min(norm.len()));
        let mut w: Vec<f64> = norm[a..b].to_vec();
        w.sort_by(f64::total_cmp);
        let median = w[w.len() / 2];
        if (norm[i] - median).abs() > IMPACT_MPS2 && last.is_none_or(|l| i - l >= gap) {
            count += 1;
            last = Some(i);
        }
    }
    count
}

fn measure(name: &'static str, trials: Vec<Trial>) -> Set {
    let rate_hz = trials[0].sample_rate().hz();
    let minutes = trials.iter().map(|t| t.duration_ns() as f64 / 6e10).sum();
    let impacts = trials.iter().map(|t| impacts(t, rate_hz)).sum();
    Set {
        name,
        psd: welch(&trials, rate_hz),
        trials,
        rate_hz,
        minutes,
        impacts,
    }
}

/// The learned detector's largest residual ratio at every forecast of `trials` through the
/// shipped tick.
fn scores(model: &ModelFile, config: &PolicyConfig, trials: &[Trial], threads: usize) -> Vec<f64> {
    parallel_map(trials, threads, |t| {
        let mut tick = Tick::new(model, config).expect("tick");
        let mut out = Vec::new();
        for (i, (&stamp_ns, values)) in t.stamps_ns().iter().zip(t.samples()).enumerate() {
            let imu = ImuSample {
                seq: i as u64,
                stamp_ns,
                values: *values,
            };
            let o = tick.on_sample(&imu, 1_000_000_000 + stamp_ns, 0, &mut NoClock);
            if let Some(r) = o.residual {
                out.push(f64::from(r.largest_ratio()));
            }
        }
        out
    })
    .into_iter()
    .flatten()
    .collect()
}

fn quantiles(mut x: Vec<f64>) -> String {
    x.sort_by(f64::total_cmp);
    let q = |p: f64| x[((x.len() - 1) as f64 * p).round() as usize];
    let above = x.iter().filter(|&&v| v > 1.0).count() as f64 / x.len() as f64;
    format!(
        "median {:.3}, p90 {:.3}, p99 {:.3}, p99.9 {:.3}; above 1: {:.2} % of {} forecasts",
        q(0.5),
        q(0.9),
        q(0.99),
        q(0.999),
        100.0 * above,
        x.len()
    )
}

fn band_rms(psd: &[f64], rate_hz: f64, (lo, hi): (f64, f64)) -> f64 {
    let df = rate_hz / SEGMENT as f64;
    psd.iter()
        .enumerate()
        .filter(|(f, _)| {
            let hz = *f as f64 * df;
            hz >= lo && hz < hi
        })
        .map(|(_, p)| p * df)
        .sum::<f64>()
        .sqrt()
}

fn load(path: &str) -> (ModelFile, PolicyConfig) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let model = ModelFile::load(root.join(path)).expect("model");
    let policy_path = if path.contains("borealtc") {
        "models/policy_husky.toml"
    } else {
        "models/policy_sim.toml"
    };
    // The tick takes the model file's calibrated thresholds, as the supervisor runs it.
    let config = PolicyConfig::load(root.join(policy_path))
        .expect("policy")
        .config;
    (model, config)
}

fn simulated(profile: &RoverProfile, threads: usize) -> Vec<Trial> {
    let entries = normal_dataset(1);
    parallel_map(&entries, threads, |e| {
        simulate(&e.scenario.clone().with_rover(profile), e.seed).expect("simulate")
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(boreal), Some(png)) = (args.first(), args.get(1)) else {
        return Err("usage: sim_vs_real BOREALTC_DIR OUT.png [THREADS]".into());
    };
    let threads = args.get(2).and_then(|t| t.parse().ok()).unwrap_or(2);
    let start = std::time::Instant::now();
    let real: Vec<Trial> = borealtc_files(boreal)?
        .iter()
        .map(Trial::load_any)
        .collect::<Result<_, _>>()?;
    let sets = [
        measure(
            "simulated AsguardIV-like",
            simulated(&RoverProfile::asguard(), threads),
        ),
        measure(
            "simulated Husky-like",
            simulated(&RoverProfile::husky(), threads),
        ),
        measure("BorealTC Husky (real)", real),
    ];
    for s in &sets {
        println!(
            "{}: {} trials, {:.1} min at {:.0} Hz; impacts (|f| off its 1 s median by > 3 m/s^2): {} = {:.2} a minute",
            s.name,
            s.trials.len(),
            s.minutes,
            s.rate_hz,
            s.impacts,
            s.impacts as f64 / s.minutes
        );
    }
    println!("\nRMS per band (m/s^2 for accelerometer axes, rad/s for gyro axes):");
    print!("| axis | set |");
    for (lo, hi) in BANDS {
        print!(" {lo} to {hi} Hz |");
    }
    println!("\n|---|---|{}", "---|".repeat(BANDS.len()));
    for (axis, axis_name) in IMU_AXIS_NAMES.iter().enumerate() {
        for s in &sets {
            print!("| {axis_name} | {} |", s.name);
            for b in BANDS {
                print!(" {:.4} |", band_rms(&s.psd[axis], s.rate_hz, b));
            }
            println!();
        }
    }
    println!("\nThe learned detector's score (largest residual ratio; 1 = threshold):");
    let (sim_model, sim_config) = load("models/paper_sim.json");
    let (real_model, real_config) = load("models/paper_borealtc.json");
    for (label, model, config, set) in [
        (
            "paper_sim on simulated AsguardIV-like",
            &sim_model,
            &sim_config,
            &sets[0],
        ),
        ("paper_sim on BorealTC", &sim_model, &sim_config, &sets[2]),
        (
            "paper_borealtc on BorealTC",
            &real_model,
            &real_config,
            &sets[2],
        ),
        (
            "paper_borealtc on simulated Husky-like",
            &real_model,
            &real_config,
            &sets[1],
        ),
    ] {
        println!(
            "  {label}: {}",
            quantiles(scores(model, config, &set.trials, threads))
        );
    }
    draw(Path::new(png), &sets)?;
    println!("\nfigure: {png}; {:.0} s", start.elapsed().as_secs_f64());
    Ok(())
}

fn draw(png: &Path, sets: &[Set]) -> Result<(), Box<dyn std::error::Error>> {
    tipguard_plot::ensure_font()?;
    let root = BitMapBackend::new(png, (1500, 1100)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(
        "IMU spectra on normal driving: simulated rovers against BorealTC's Husky (Welch, 2.56 s Hann segments)",
        ("sans-serif", 22),
    )?;
    let colours = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
    ];
    for (axis, panel) in root.split_evenly((3, 2)).iter().enumerate() {
        // Row by row: ax gx / ay gy / az gz.
        let axis = [0, 3, 1, 4, 2, 5][axis];
        let all: Vec<f64> = sets
            .iter()
            .flat_map(|s| s.psd[axis].iter().skip(1).copied())
            .filter(|p| *p > 0.0)
            .collect();
        let lo = all.iter().copied().fold(f64::MAX, f64::min).max(1e-12);
        let hi = all.iter().copied().fold(f64::MIN, f64::max);
        let unit = if axis < 3 {
            "(m/s^2)^2/Hz"
        } else {
            "(rad/s)^2/Hz"
        };
        let mut chart = ChartBuilder::on(panel)
            .margin(8)
            .caption(IMU_AXIS_NAMES[axis], ("sans-serif", 18))
            .x_label_area_size(36)
            .y_label_area_size(80)
            .build_cartesian_2d((0.3f64..50.0).log_scale(), (lo..hi * 2.0).log_scale())?;
        chart
            .configure_mesh()
            .x_desc("Hz")
            .y_desc(unit)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .label_style(("sans-serif", 13))
            .draw()?;
        for (s, colour) in sets.iter().zip(colours) {
            let df = s.rate_hz / SEGMENT as f64;
            chart
                .draw_series(LineSeries::new(
                    s.psd[axis]
                        .iter()
                        .enumerate()
                        .skip(1)
                        .map(|(f, p)| (f as f64 * df, p.max(lo))),
                    colour.stroke_width(2),
                ))?
                .label(s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour));
        }
        if axis == 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerLeft)
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()?;
        }
    }
    root.present()?;
    Ok(())
}
