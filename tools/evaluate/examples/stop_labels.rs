//! Issue 31 item 5, the first measurement: can a small supervised head on the tick's own
//! readings tell "a stop now keeps the rover upright and driving on does not" (the frozen stop
//! window's labels, `StopWindow::labels`) from harmless driving, and does that carry to a
//! dynamic family it never saw?
//!
//! Every run of the closed loop's training set (`closed_loop_train_dataset`) is simulated open
//! loop and fed through the shipped tick (with the dynamic stability guard's readings on);
//! each sample gets six causal features: the tilt margin and its rate, the force-angle
//! stability margin and load, the learned detector's largest residual ratio (held between
//! forecasts, log 1 + r) and the gyro norm. A logistic regression (Newton's method, classes
//! weighted equally, standardised on its own training samples) is fit on every labelled
//! sample, and once per dynamic family leaving that family's runs out (leave-one-family-out).
//! Reported: the ranking quality (AUC) of each feature alone and of the fit, and, in open loop,
//! what a latched stop at the head's first alarm would do: its threshold is the highest score
//! on the training runs that stay upright (so no false alarm there by construction), and a
//! tipping run counts as saved when its first alarm falls in a saving range.
//!
//! `cargo run --release -p tipguard-evaluate --example stop_labels -- [THREADS]`
//!
//! No held-out run is looked at: this chooses nothing yet.

use tipguard_core::{NoClock, Tick};
use tipguard_evaluate::{StopWindow, parallel_map, stop_window};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_rover_sim::{DatasetEntry, RoverProfile, closed_loop_train_dataset, simulate};
use tipguard_wire::ImuSample;

const FEATURES: [&str; 6] = [
    "tilt margin",
    "tilt margin rate",
    "stability margin",
    "stability load",
    "residual ratio",
    "gyro norm",
];

/// One run: its features and labels per sample, and its stop window.
struct Run {
    family: Option<String>,
    window: StopWindow,
    stamps_s: Vec<f64>,
    x: Vec<[f64; 6]>,
    labels: Vec<Option<bool>>,
}

fn features(model: &ModelFile, config: &PolicyConfig, entry: &DatasetEntry) -> Run {
    let profile = RoverProfile::asguard().stopping;
    let window = stop_window(entry, &profile).expect("stop window");
    let trial = simulate(&entry.scenario, entry.seed).expect("simulate");
    let mut tick = Tick::new(model, config).expect("tick");
    let mut last = [0.0f64; 6];
    let mut x = Vec::with_capacity(trial.len());
    for (i, (&stamp_ns, values)) in trial.stamps_ns().iter().zip(trial.samples()).enumerate() {
        let imu = ImuSample {
            seq: i as u64,
            stamp_ns,
            values: *values,
        };
        let out = tick.on_sample(&imu, 1_000_000_000 + stamp_ns, 0, &mut NoClock);
        if let Some(t) = out.tilt {
            last[0] = f64::from(t.margin_rad).to_degrees();
            last[1] = f64::from(t.margin_rate_radps).to_degrees();
        }
        if let Some(s) = out.stability {
            last[2] = f64::from(s.margin_rad).to_degrees();
            last[3] = f64::from(s.load_g);
        }
        if let Some(r) = out.residual {
            let ratio = r
                .mse_ratio
                .iter()
                .chain(&r.mae_ratio)
                .copied()
                .filter(|v| v.is_finite())
                .fold(0.0f32, f32::max);
            last[4] = f64::from(ratio).ln_1p();
        }
        let g = &values[3..6];
        last[5] = f64::from(g.iter().map(|v| v * v).sum::<f32>().sqrt());
        x.push(last);
    }
    let labels = window.labels(trial.stamps_ns());
    Run {
        family: entry.scenario.family.clone(),
        window,
        stamps_s: trial.stamps_ns().iter().map(|&n| n as f64 * 1e-9).collect(),
        x,
        labels,
    }
}

/// A logistic regression on standardised features.
struct Head {
    mean: [f64; 6],
    std: [f64; 6],
    w: [f64; 7],
}

impl Head {
    fn score(&self, x: &[f64; 6]) -> f64 {
        let linear: f64 = (0..6)
            .map(|k| self.w[k] * (x[k] - self.mean[k]) / self.std[k])
            .sum();
        self.w[6] + linear
    }

    /// Newton's method on the class-balanced log loss with a small ridge.
    fn fit(samples: &[(&[f64; 6], bool)]) -> Head {
        let n = samples.len() as f64;
        let mut mean = [0.0; 6];
        let mut std = [0.0; 6];
        for (x, _) in samples {
            for k in 0..6 {
                mean[k] += x[k] / n;
            }
        }
        for (x, _) in samples {
            for k in 0..6 {
                std[k] += (x[k] - mean[k]).powi(2) / n;
            }
        }
        let std = std.map(|v: f64| v.sqrt().max(1e-9));
        let positives = samples.iter().filter(|(_, y)| *y).count() as f64;
        let (w_pos, w_neg) = (
            0.5 * n / positives.max(1.0),
            0.5 * n / (n - positives).max(1.0),
        );
        let mut head = Head {
            mean,
            std,
            w: [0.0; 7],
        };
        for _ in 0..25 {
            let mut grad = [0.0; 7];
            let mut hess = [[0.0; 7]; 7];
            for (x, y) in samples {
                let mut v = [1.0; 7];
                for k in 0..6 {
                    v[k] = (x[k] - head.mean[k]) / head.std[k];
                }
                let p = 1.0 / (1.0 + (-head.score(x)).exp());
                let weight = if *y { w_pos } else { w_neg };
                let r = weight * (p - f64::from(u8::from(*y)));
                let h = weight * p * (1.0 - p);
                for a in 0..7 {
                    grad[a] += r * v[a];
                    for b in 0..7 {
                        hess[a][b] += h * v[a] * v[b];
                    }
                }
            }
            for a in 0..7 {
                grad[a] += 1e-3 * head.w[a];
                hess[a][a] += 1e-3;
            }
            let step = solve(hess, grad);
            for (w, s) in head.w.iter_mut().zip(step) {
                *w -= s;
            }
        }
        head
    }
}

/// Solves `a x = b` (Gaussian elimination with partial pivoting; `a` is positive definite).
fn solve(mut a: [[f64; 7]; 7], mut b: [f64; 7]) -> [f64; 7] {
    for c in 0..7 {
        let p = (c..7)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..7 {
            let f = a[r][c] / a[c][c];
            let pivot = a[c];
            for (v, p) in a[r][c..].iter_mut().zip(&pivot[c..]) {
                *v -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; 7];
    for c in (0..7).rev() {
        let s: f64 = (c + 1..7).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    x
}

/// The probability that a positive scores above a negative (ties count half).
fn auc(scored: &mut [(f64, bool)]) -> f64 {
    scored.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut rank_sum, mut i) = (0.0, 0);
    while i < scored.len() {
        let mut j = i;
        while j + 1 < scored.len() && scored[j + 1].0 == scored[i].0 {
            j += 1;
        }
        let rank = 0.5 * (i + j) as f64 + 1.0;
        rank_sum += rank * scored[i..=j].iter().filter(|s| s.1).count() as f64;
        i = j + 1;
    }
    let pos = scored.iter().filter(|s| s.1).count() as f64;
    let neg = scored.len() as f64 - pos;
    (rank_sum - pos * (pos + 1.0) / 2.0) / (pos * neg)
}

/// Of `runs`, judged by `head` at threshold `thr`: (AUC over labelled samples, upright runs
/// with an alarm, upright runs, tipping runs saved by a stop at the first alarm, tipping runs).
fn judge(runs: &[&Run], head: &Head, thr: f64) -> (f64, usize, usize, usize, usize) {
    let mut scored: Vec<(f64, bool)> = Vec::new();
    let (mut false_alarms, mut upright, mut saved, mut tipping) = (0, 0, 0, 0);
    for run in runs {
        for (x, l) in run.x.iter().zip(&run.labels) {
            if let Some(y) = l {
                scored.push((head.score(x), *y));
            }
        }
        let first = run.x.iter().position(|x| head.score(x) > thr);
        if run.window.tips_unsupervised {
            tipping += 1;
            if let Some(i) = first {
                let t = run.stamps_s[i];
                saved += usize::from(
                    run.window
                        .saving_s
                        .iter()
                        .any(|&[a, b]| t >= f64::from(a) && t <= f64::from(b)),
                );
            }
        } else {
            upright += 1;
            false_alarms += usize::from(first.is_some());
        }
    }
    (auc(&mut scored), false_alarms, upright, saved, tipping)
}

fn fit_on(runs: &[&Run]) -> (Head, f64) {
    let samples: Vec<(&[f64; 6], bool)> = runs
        .iter()
        .flat_map(|r| r.x.iter().zip(&r.labels))
        .filter_map(|(x, l)| l.map(|y| (x, y)))
        .collect();
    let head = Head::fit(&samples);
    let thr = runs
        .iter()
        .filter(|r| !r.window.tips_unsupervised)
        .flat_map(|r| r.x.iter().map(|x| head.score(x)))
        .fold(f64::NEG_INFINITY, f64::max);
    (head, thr)
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let model = ModelFile::load("models/paper_sim.json").expect("run from the repository root");
    let mut config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    // The stability guard's readings are features; its level is not used here.
    config.stability.enabled = true;
    let entries = closed_loop_train_dataset();
    let start = std::time::Instant::now();
    let runs: Vec<Run> = parallel_map(&entries, threads, |e| features(&model, &config, e));
    let all: Vec<&Run> = runs.iter().collect();
    let labelled = |pred: fn(bool) -> bool| {
        all.iter()
            .flat_map(|r| &r.labels)
            .filter(|l| l.is_some_and(pred))
            .count()
    };
    println!(
        "{} training runs ({} tip without a supervisor), {} samples saving, {} not, {:.0} s",
        runs.len(),
        runs.iter().filter(|r| r.window.tips_unsupervised).count(),
        labelled(|y| y),
        labelled(|y| !y),
        start.elapsed().as_secs_f64()
    );
    for (k, name) in FEATURES.iter().enumerate() {
        let mut scored: Vec<(f64, bool)> = all
            .iter()
            .flat_map(|r| r.x.iter().zip(&r.labels))
            .filter_map(|(x, l)| l.map(|y| (x[k], y)))
            .collect();
        let a = auc(&mut scored);
        println!("  {name} alone: AUC {:.3}", a.max(1.0 - a));
    }
    let (head, thr) = fit_on(&all);
    let (a, fa, up, saved, tipping) = judge(&all, &head, thr);
    println!(
        "all training runs: AUC {a:.3}; first alarm at threshold {thr:.2}: {fa} of {up} \
         upright runs alarmed, {saved} of {tipping} tipping runs saved"
    );
    println!(
        "  weights (standardised; bias last): {:?}",
        head.w.map(|w| (w * 100.0).round() / 100.0)
    );
    for family in tipguard_rover_sim::DYNAMIC_FAMILIES {
        let inside = |r: &&Run| r.family.as_deref() == Some(*family);
        let train: Vec<&Run> = all.iter().copied().filter(|r| !inside(r)).collect();
        let test: Vec<&Run> = all.iter().copied().filter(inside).collect();
        let (head, thr) = fit_on(&train);
        let (a, fa, up, saved, tipping) = judge(&test, &head, thr);
        println!(
            "left out {family}: AUC {a:.3}; {fa} of {up} upright runs alarmed, {saved} of \
             {tipping} tipping runs saved"
        );
    }
}
