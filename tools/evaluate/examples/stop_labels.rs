//! Issue 31 item 5, the first measurement: can a small supervised head on the tick's own
//! readings tell "a stop now keeps the rover upright and driving on does not" (the frozen stop
//! window's labels, `StopWindow::labels`) from harmless driving, and does that carry to a
//! dynamic family it never saw?
//!
//! Every run of the closed loop's training set (`closed_loop_train_dataset`) is simulated open
//! loop and fed through the shipped tick (with the dynamic stability guard's readings on);
//! each sample gets six causal readings: the tilt margin and its rate, the force-angle
//! stability margin and load, the learned detector's largest residual ratio (held between
//! forecasts, log 1 + r) and the gyro norm; and, as memory, each reading's extreme over the
//! last 0.5 s and its change over 0.3 s (18 features). A logistic regression (Newton's
//! method, classes weighted equally, standardised on its own training samples) is fit on
//! every labelled sample, and once per dynamic family leaving that family's runs out
//! (leave-one-family-out). Reported: the ranking quality (AUC) of each feature alone and of
//! the fit, and, in open loop, what a latched stop at the head's first alarm would do at the
//! thresholds where 0, 1 or 2 of the upright training runs alarm (each run's peak score); a
//! tipping run counts as saved when its first alarm falls in a saving range (an alarm before
//! the window opens counts as not saved, and is counted apart).
//!
//! With `--imu`, each sample also gets the IMU window's own features (issue 31's next
//! question: does the raw IMU carry what the six readings lack?): per axis, the sample, its
//! means over 0.1 s and 0.5 s, its extremes and spread over 0.5 s, and its 0.5 s mean's change
//! from the 0.5 s before ([`imu_window`], 42 more features, 60 in all).
//!
//! With `--dump PATH` it also writes every sample (run, family, whether it tips without a
//! supervisor, time, label, whether a stop there saves, whether the window is open, and the
//! features) to a CSV file, for a model fitted outside it (`scripts/recurrent_head.py`).
//!
//! `cargo run --release -p tipguard-evaluate --example stop_labels -- [THREADS] [--imu] [--first-alarm] [--dump PATH]`
//!
//! No held-out run is looked at: this chooses nothing yet.

use tipguard_core::{NoClock, Tick};
use tipguard_evaluate::{StopWindow, parallel_map, stop_window};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{DatasetEntry, closed_loop_train_dataset, simulate};
use tipguard_wire::ImuSample;

/// The tick's six readings per sample.
const BASE: [&str; 6] = [
    "tilt margin",
    "tilt margin rate",
    "stability margin",
    "stability load",
    "residual ratio",
    "gyro norm",
];
/// Features per sample: the six readings, each one's extreme over the last 0.5 s (the
/// minimum of a margin, the maximum of the rest), and each one's change over 0.3 s: memory
/// the readings alone lack.
const N: usize = 18;
const MEMORY: usize = 50;
const CHANGE: usize = 30;
/// The short mean of the IMU window's features, samples.
const SHORT: usize = 10;
/// The IMU window's features per sample ([`imu_window`]).
const IMU_N: usize = 42;
const AXES: [&str; 6] = [
    "accel x", "accel y", "accel z", "gyro x", "gyro y", "gyro z",
];
const IMU_STATS: [&str; 7] = [
    "now",
    "mean 0.1 s",
    "mean 0.5 s",
    "min 0.5 s",
    "max 0.5 s",
    "std 0.5 s",
    "0.5 s mean change",
];

fn feature_name(k: usize) -> String {
    if k >= N {
        let k = k - N;
        return format!("{} {}", AXES[k / 7], IMU_STATS[k % 7]);
    }
    match k / 6 {
        0 => BASE[k].to_owned(),
        1 => format!("{} extreme over 0.5 s", BASE[k % 6]),
        _ => format!("{} change over 0.3 s", BASE[k % 6]),
    }
}

/// The memory features of sample `i` from the readings so far (causal).
fn with_memory(base: &[[f64; 6]], i: usize) -> Vec<f64> {
    let mut x = vec![0.0; N];
    let from = i.saturating_sub(MEMORY - 1);
    for k in 0..6 {
        x[k] = base[i][k];
        let window = base[from..=i].iter().map(|b| b[k]);
        x[6 + k] = if k == 0 || k == 2 {
            window.fold(f64::INFINITY, f64::min)
        } else {
            window.fold(f64::NEG_INFINITY, f64::max)
        };
        x[12 + k] = base[i][k] - base[i.saturating_sub(CHANGE)][k];
    }
    x
}

/// The IMU window's features of sample `i` (with `--imu`; causal), per axis: the sample, its
/// mean over the last 0.1 s and 0.5 s, its minimum, maximum and standard deviation over the
/// last 0.5 s, and the change of the 0.5 s mean from the 0.5 s before: [`IMU_N`] in all.
fn imu_window(samples: &[[f32; 6]], i: usize) -> Vec<f64> {
    let span =
        |from: usize, to: usize, k: usize| samples[from..=to].iter().map(move |s| f64::from(s[k]));
    let mean =
        |from: usize, to: usize, k: usize| span(from, to, k).sum::<f64>() / (to + 1 - from) as f64;
    let short = i.saturating_sub(SHORT - 1);
    let from = i.saturating_sub(MEMORY - 1);
    let before_to = from.saturating_sub(1);
    let before_from = before_to.saturating_sub(MEMORY - 1);
    let mut x = Vec::with_capacity(IMU_N);
    for (k, now) in samples[i].iter().enumerate() {
        let m = mean(from, i, k);
        let var = span(from, i, k).map(|v| (v - m).powi(2)).sum::<f64>() / (i + 1 - from) as f64;
        x.extend([
            f64::from(*now),
            mean(short, i, k),
            m,
            span(from, i, k).fold(f64::INFINITY, f64::min),
            span(from, i, k).fold(f64::NEG_INFINITY, f64::max),
            var.sqrt(),
            m - mean(before_from, before_to, k),
        ]);
    }
    x
}

/// One run: its features and labels per sample, and its stop window.
struct Run {
    /// The scenario and seed, as `simulate --scenario S --seed N` names them.
    name: String,
    family: Option<String>,
    window: StopWindow,
    stamps_s: Vec<f64>,
    x: Vec<Vec<f64>>,
    labels: Vec<Option<bool>>,
}

impl Run {
    /// A latched stop at sample `i` keeps the run upright ([`StopWindow::saves_at`]).
    fn saves(&self, i: usize) -> bool {
        self.window.saves_at(self.stamps_s[i])
    }

    /// The run's window is open at sample `i` ([`StopWindow::open_at`]): before, its IMU
    /// cannot yet be told from its twin's.
    fn open(&self, i: usize) -> bool {
        self.window.open_at(self.stamps_s[i])
    }
}

fn features(model: &ModelFile, config: &PolicyConfig, entry: &DatasetEntry, imu: bool) -> Run {
    let profile = RoverProfile::asguard().stopping;
    let window = stop_window(entry, &profile).expect("stop window");
    let trial = simulate(&entry.scenario, entry.seed).expect("simulate");
    let mut tick = Tick::new(model, config).expect("tick");
    let mut last = [0.0f64; 6];
    let mut base = Vec::with_capacity(trial.len());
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
            last[4] = f64::from(r.largest_ratio()).ln_1p();
        }
        let g = &values[3..6];
        last[5] = f64::from(g.iter().map(|v| v * v).sum::<f32>().sqrt());
        base.push(last);
    }
    let x = (0..base.len())
        .map(|i| {
            let mut x = with_memory(&base, i);
            if imu {
                x.extend(imu_window(trial.samples(), i));
            }
            x
        })
        .collect();
    let labels = window.labels(trial.stamps_ns());
    Run {
        name: format!("{} seed {}", entry.scenario.name, entry.seed),
        family: entry.scenario.family.clone(),
        window,
        stamps_s: trial.stamps_ns().iter().map(|&n| n as f64 * 1e-9).collect(),
        x,
        labels,
    }
}

/// A logistic regression on standardised features.
struct Head {
    mean: Vec<f64>,
    std: Vec<f64>,
    /// Weights, the bias last.
    w: Vec<f64>,
}

impl Head {
    fn score(&self, x: &[f64]) -> f64 {
        let n = self.mean.len();
        let linear: f64 = (0..n)
            .map(|k| self.w[k] * (x[k] - self.mean[k]) / self.std[k])
            .sum();
        self.w[n] + linear
    }

    /// Newton's method on the class-balanced log loss with the given ridge.
    fn fit(samples: &[(&[f64], bool)], ridge: f64) -> Head {
        let d = samples[0].0.len();
        let n = samples.len() as f64;
        let mut mean = vec![0.0; d];
        let mut std = vec![0.0; d];
        for (x, _) in samples {
            for (m, v) in mean.iter_mut().zip(x.iter()) {
                *m += v / n;
            }
        }
        for (x, _) in samples {
            for ((s, v), m) in std.iter_mut().zip(x.iter()).zip(&mean) {
                *s += (v - m).powi(2) / n;
            }
        }
        let std = std.into_iter().map(|v: f64| v.sqrt().max(1e-9)).collect();
        let positives = samples.iter().filter(|(_, y)| *y).count() as f64;
        let (w_pos, w_neg) = (
            0.5 * n / positives.max(1.0),
            0.5 * n / (n - positives).max(1.0),
        );
        let mut head = Head {
            mean,
            std,
            w: vec![0.0; d + 1],
        };
        let mut v = vec![1.0; d + 1];
        for _ in 0..25 {
            let mut grad = vec![0.0; d + 1];
            let mut hess = vec![vec![0.0; d + 1]; d + 1];
            for (x, y) in samples {
                for k in 0..d {
                    v[k] = (x[k] - head.mean[k]) / head.std[k];
                }
                let p = 1.0 / (1.0 + (-head.score(x)).exp());
                let weight = if *y { w_pos } else { w_neg };
                let r = weight * (p - f64::from(u8::from(*y)));
                let h = weight * p * (1.0 - p);
                for (a, row) in hess.iter_mut().enumerate() {
                    grad[a] += r * v[a];
                    let hv = h * v[a];
                    // The lower triangle; mirrored below.
                    for (cell, vb) in row[..=a].iter_mut().zip(&v) {
                        *cell += hv * vb;
                    }
                }
            }
            // Mirror the lower triangle: row a's first a cells into column a.
            for a in 0..=d {
                let (upper, lower) = hess.split_at_mut(a);
                for (b, row) in upper.iter_mut().enumerate() {
                    row[a] = lower[0][b];
                }
                grad[a] += ridge * head.w[a];
                hess[a][a] += ridge;
            }
            let step = solve(hess, grad);
            let size = step.iter().map(|s| s.abs()).fold(0.0, f64::max);
            for (w, s) in head.w.iter_mut().zip(step) {
                *w -= s;
            }
            if size < 1e-6 {
                break;
            }
        }
        head
    }
}

/// Solves `a x = b` (Gaussian elimination with partial pivoting; `a` is positive definite).
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap_or(c);
        a.swap(c, p);
        b.swap(c, p);
        let pivot = a[c].clone();
        for r in c + 1..n {
            let f = a[r][c] / pivot[c];
            for (v, p) in a[r][c..].iter_mut().zip(&pivot[c..]) {
                *v -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for c in (0..n).rev() {
        let s: f64 = (c + 1..n).map(|k| a[c][k] * x[k]).sum();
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

/// What a latched stop at the first alarm does to `runs`.
struct Judged {
    /// AUC over the labelled samples.
    auc: f64,
    /// Upright runs with an alarm, of `upright`.
    false_alarms: usize,
    upright: usize,
    /// Tipping runs whose first alarm falls in a saving range, of `tipping`.
    saved: usize,
    /// Tipping runs whose first alarm came before their window opened (the IMU not yet
    /// telling them from a harmless run: a stop there is a guess, counted as not saved).
    early: usize,
    tipping: usize,
}

fn judge(runs: &[&Run], head: &Head, thr: f64) -> Judged {
    let mut scored: Vec<(f64, bool)> = Vec::new();
    let mut j = Judged {
        auc: 0.0,
        false_alarms: 0,
        upright: 0,
        saved: 0,
        early: 0,
        tipping: 0,
    };
    for run in runs {
        for (x, l) in run.x.iter().zip(&run.labels) {
            if let Some(y) = l {
                scored.push((head.score(x), *y));
            }
        }
        let first = run.x.iter().position(|x| head.score(x) > thr);
        if run.window.tips_unsupervised {
            j.tipping += 1;
            if let Some(i) = first {
                // An alarm before the window opens is a guess, not saved (counted apart).
                let early = !run.open(i);
                j.saved += usize::from(run.saves(i) && !early);
                j.early += usize::from(early);
            }
        } else {
            j.upright += 1;
            j.false_alarms += usize::from(first.is_some());
        }
    }
    j.auc = auc(&mut scored);
    j
}

/// How the head is fit.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Fit {
    /// On every labelled sample, classes weighted equally.
    PerSample,
    /// For the first alarm (`--first-alarm`): starting from the per-sample fit, refit
    /// [`ROUNDS`] times on each tipping run's [`TOP_SAVING`] highest-scoring samples inside its
    /// saving ranges against each upright run's [`TOP_UPRIGHT`] highest-scoring samples (the
    /// ones that set the threshold), with a ridge of 1 (a few hundred samples): the criterion
    /// the first alarm is judged by, a tipping run's best saving moment above every upright
    /// run's worst.
    FirstAlarm,
}
const ROUNDS: usize = 10;
const TOP_SAVING: usize = 5;
const TOP_UPRIGHT: usize = 20;

/// The `k` highest-scoring of `run`'s samples that `keep` admits.
fn top<'a>(head: &Head, run: &'a Run, k: usize, keep: impl Fn(usize) -> bool) -> Vec<&'a [f64]> {
    let mut scored: Vec<(f64, usize)> = (0..run.x.len())
        .filter(|&i| keep(i))
        .map(|i| (head.score(&run.x[i]), i))
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    scored
        .iter()
        .take(k)
        .map(|&(_, i)| run.x[i].as_slice())
        .collect()
}

/// The head fit on `runs`, and the thresholds at which 0, 1 and 2 of their upright runs
/// alarm (each upright run's highest score, highest first).
fn fit_on(runs: &[&Run], fit: Fit) -> (Head, [f64; 3]) {
    let samples: Vec<(&[f64], bool)> = runs
        .iter()
        .flat_map(|r| r.x.iter().zip(&r.labels))
        .filter_map(|(x, l)| l.map(|y| (x.as_slice(), y)))
        .collect();
    let mut head = Head::fit(&samples, 1e-3);
    if fit == Fit::FirstAlarm {
        for _ in 0..ROUNDS {
            let mut set: Vec<(&[f64], bool)> = Vec::new();
            for r in runs {
                if r.window.tips_unsupervised {
                    set.extend(
                        top(&head, r, TOP_SAVING, |i| r.saves(i))
                            .into_iter()
                            .map(|x| (x, true)),
                    );
                } else {
                    set.extend(
                        top(&head, r, TOP_UPRIGHT, |_| true)
                            .into_iter()
                            .map(|x| (x, false)),
                    );
                }
            }
            head = Head::fit(&set, 1.0);
        }
    }
    let mut peaks: Vec<f64> = runs
        .iter()
        .filter(|r| !r.window.tips_unsupervised)
        .map(|r| {
            r.x.iter()
                .map(|x| head.score(x))
                .fold(f64::NEG_INFINITY, f64::max)
        })
        .collect();
    peaks.sort_by(|a, b| b.total_cmp(a));
    let at = |k: usize| peaks.get(k).copied().unwrap_or(f64::NEG_INFINITY);
    (head, [at(0), at(1), at(2)])
}

/// The six readings of a sample, rounded, for a line of text.
fn readings(x: &[f64]) -> String {
    (0..6)
        .map(|k| format!("{} {:.2}", BASE[k], x[k]))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Why the first alarm saves none: the upright runs whose peak score sets the threshold (the
/// top five, with the time and readings of the peak), and each tipping run's best score inside
/// its saving ranges against that threshold.
fn explain(runs: &[&Run], head: &Head) {
    let best = |r: &Run, keep: &dyn Fn(usize) -> bool| {
        (0..r.x.len())
            .filter(|&i| keep(i))
            .map(|i| (head.score(&r.x[i]), i))
            .fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a })
    };
    let mut upright: Vec<(f64, usize, &Run)> = runs
        .iter()
        .filter(|r| !r.window.tips_unsupervised)
        .map(|r| {
            let (score, i) = best(r, &|_| true);
            (score, i, *r)
        })
        .collect();
    upright.sort_by(|a, b| b.0.total_cmp(&a.0));
    let threshold = upright.first().map_or(f64::INFINITY, |u| u.0);
    println!("  the upright runs that set the threshold (peak score, at, readings there):");
    for (score, i, r) in upright.iter().take(5) {
        println!(
            "    {}: {score:.2} at {:.2} s; {}",
            r.name,
            r.stamps_s[*i],
            readings(&r.x[*i])
        );
    }
    println!(
        "  the tipping runs' best score inside their saving ranges (threshold {threshold:.2}):"
    );
    for r in runs.iter().filter(|r| r.window.tips_unsupervised) {
        let (score, i) = best(r, &|i| r.saves(i));
        if score.is_finite() {
            println!(
                "    {}: {score:.2} at {:.2} s ({:+.2} to the threshold); {}",
                r.name,
                r.stamps_s[i],
                score - threshold,
                readings(&r.x[i])
            );
        } else {
            println!("    {}: no saving range", r.name);
        }
    }
}

/// The head fit on `runs`, its AUC, its first alarm at the thresholds where 0, 1 and 2 of
/// their upright runs alarm, and why ([`explain`]); returns the head.
fn fit_and_report(what: &str, runs: &[&Run], fit: Fit) -> Head {
    let (head, thresholds) = fit_on(runs, fit);
    println!("{what}: AUC {:.3}", judge(runs, &head, thresholds[0]).auc);
    for (k, thr) in thresholds.iter().enumerate() {
        print_judged(
            &format!(
                "  first alarm above the upright runs' peak number {}",
                k + 1
            ),
            &judge(runs, &head, *thr),
        );
    }
    explain(runs, &head);
    head
}

fn print_judged(what: &str, j: &Judged) {
    println!(
        "{what}: {} of {} upright runs alarmed, {} of {} tipping runs saved ({} alarmed before \
         their window opened)",
        j.false_alarms, j.upright, j.saved, j.tipping, j.early
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let imu = args.iter().any(|a| a == "--imu");
    let fit = if args.iter().any(|a| a == "--first-alarm") {
        Fit::FirstAlarm
    } else {
        Fit::PerSample
    };
    let threads: usize = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let model = ModelFile::load("models/paper_sim.json").expect("run from the repository root");
    let mut config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    // The stability guard's readings are features; its level is not used here.
    config.stability.enabled = true;
    let entries = closed_loop_train_dataset();
    let start = std::time::Instant::now();
    let runs: Vec<Run> = parallel_map(&entries, threads, |e| features(&model, &config, e, imu));
    let all: Vec<&Run> = runs.iter().collect();
    // `--dump PATH`: every sample's features, label, and whether a stop there saves and the
    // window is open, as CSV, for a model fitted outside this example.
    if let Some(path) = args.iter().skip_while(|a| *a != "--dump").nth(1) {
        dump(path, &all).expect("--dump PATH is writable");
    }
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
    for k in 0..all[0].x[0].len() {
        let mut scored: Vec<(f64, bool)> = all
            .iter()
            .flat_map(|r| r.x.iter().zip(&r.labels))
            .filter_map(|(x, l)| l.map(|y| (x[k], y)))
            .collect();
        let a = auc(&mut scored);
        println!("  {} alone: AUC {:.3}", feature_name(k), a.max(1.0 - a));
    }
    let head = fit_and_report("all training runs", &all, fit);
    println!(
        "  weights (standardised; bias last): {:?}",
        head.w
            .iter()
            .map(|w| (w * 100.0).round() / 100.0)
            .collect::<Vec<_>>()
    );
    // The slides' twins read the same as the tipping slides inside their saving ranges (see
    // `explain`): without the slides (their tip-overs, twins and the slip scenario), refit,
    // and judge the rest at their own upright peaks.
    let no_slides: Vec<&Run> = all
        .iter()
        .copied()
        .filter(|r| !r.name.contains("slip"))
        .collect();
    fit_and_report(
        &format!("without the slides ({} runs)", no_slides.len()),
        &no_slides,
        fit,
    );
    for family in tipguard_rover_sim::DYNAMIC_FAMILIES {
        let inside = |r: &&Run| r.family.as_deref() == Some(*family);
        let train: Vec<&Run> = all.iter().copied().filter(|r| !inside(r)).collect();
        let test: Vec<&Run> = all.iter().copied().filter(inside).collect();
        let (head, thresholds) = fit_on(&train, fit);
        let j0 = judge(&test, &head, thresholds[0]);
        println!("left out {family}: AUC {:.3}", j0.auc);
        print_judged("  at the others' upright peak", &j0);
        print_judged(
            "  at the others' third upright peak",
            &judge(&test, &head, thresholds[2]),
        );
    }
}

/// Writes every sample of `runs` to `path` (`--dump`).
fn dump(path: &str, runs: &[&Run]) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let width = runs.first().map_or(0, |r| r.x.first().map_or(0, Vec::len));
    write!(out, "run,family,tips,t,label,saves,open")?;
    for k in 0..width {
        write!(out, ",{}", feature_name(k).replace(' ', "_"))?;
    }
    writeln!(out)?;
    for r in runs {
        for (i, x) in r.x.iter().enumerate() {
            let label = match r.labels[i] {
                None => -1,
                Some(false) => 0,
                Some(true) => 1,
            };
            write!(
                out,
                "{},{},{},{:.3},{label},{},{}",
                r.name,
                r.family.as_deref().unwrap_or("catalogue"),
                u8::from(r.window.tips_unsupervised),
                r.stamps_s[i],
                u8::from(r.saves(i)),
                u8::from(r.open(i))
            )?;
            for v in x {
                write!(out, ",{v:.6}")?;
            }
            writeln!(out)?;
        }
    }
    out.flush()
}
