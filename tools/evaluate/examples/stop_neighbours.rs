//! Issue 31 item 5, without a model: does the IMU window carry what a first alarm needs at
//! all? `stop_labels` fit heads (logistic, linear) and found none that sets the saving moments
//! of the dynamic tip-overs apart from the peaks of the harmless runs. This asks the data
//! directly, by nearest neighbours, which assume no shape of the boundary.
//!
//! Every run of the closed loop's training set (`closed_loop_train_dataset`) is simulated open
//! loop with its frozen stop window. Each sample gets a descriptor of its IMU window: per axis,
//! the means of ten blocks of 5 samples (the last 0.5 s) and of ten blocks of 20 samples (the
//! last 2 s), each axis standardised over all runs: 120 numbers. The references are every 5th
//! sample of the upright runs and every sample inside a tipping run's saving ranges once its
//! window has opened (before, it reads as its twin's by the window's definition). A sample's
//! score is `d_up / d_tip`: its distance to the nearest upright reference over its distance to
//! the nearest saving one, both taken from *other* runs (never its own; a tipping run's twin is
//! another run and counts as upright). A score above 1 says the sample looks more like some
//! other run's saving moment than like any harmless moment.
//!
//! Judged as `stop_labels` judges a head: a latched stop at the first sample (every 2nd sample
//! is scored) whose score passes the highest score of any upright run (no false alarm on the
//! training runs by construction), or the second or third highest; a tipping run is saved when
//! that first alarm falls in a saving range after its window opens (one before is counted
//! apart, not saved). Once with every other run as a reference, and once
//! per dynamic family with that family's runs taken out of the references and the threshold
//! from the other families' upright runs (leave-one-family-out).
//!
//! `cargo run --release -p tipguard-evaluate --example stop_neighbours -- [THREADS]`
//!
//! No held-out run is looked at: this chooses nothing.

use tipguard_evaluate::{StopWindow, parallel_map, stop_window};
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::{DYNAMIC_FAMILIES, closed_loop_train_dataset, simulate};

/// Numbers per descriptor: 6 axes x (10 short blocks + 10 long blocks).
const D: usize = 120;
const SHORT: usize = 5;
const LONG: usize = 20;
const BLOCKS: usize = 10;
/// The first sample with a whole long window.
const FIRST: usize = LONG * BLOCKS;

struct Run {
    name: String,
    family: Option<String>,
    window: StopWindow,
    stamps_s: Vec<f64>,
    /// Raw descriptors (unstandardised), one per sample from [`FIRST`]; `None` before.
    desc: Vec<Option<[f32; D]>>,
}

impl Run {
    fn tips(&self) -> bool {
        self.window.tips_unsupervised
    }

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

fn describe(samples: &[[f32; 6]], i: usize) -> Option<[f32; D]> {
    if i + 1 < FIRST {
        return None;
    }
    let mut d = [0.0f32; D];
    for k in 0..6 {
        for (width, base) in [(SHORT, 0), (LONG, BLOCKS)] {
            for blk in 0..BLOCKS {
                let end = i + 1 - (BLOCKS - 1 - blk) * width;
                let sum: f32 = samples[end - width..end].iter().map(|s| s[k]).sum();
                d[k * 2 * BLOCKS + base + blk] = sum / width as f32;
            }
        }
    }
    Some(d)
}

fn dist2(a: &[f32; D], b: &[f32; D]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// A reference descriptor: its run, its family's index ([`family_index`]), and whether it is a
/// saving moment (else an upright run's).
struct Reference {
    run: usize,
    family: usize,
    saving: bool,
    d: [f32; D],
}

/// Index of a run's family: the dynamic families in order, then one for catalogue scenarios.
fn family_index(family: Option<&str>) -> usize {
    family
        .and_then(|f| DYNAMIC_FAMILIES.iter().position(|d| *d == f))
        .unwrap_or(DYNAMIC_FAMILIES.len())
}
const FAMILIES: usize = 6;

/// Nearest squared distances of a sample to the references of each family, upright and
/// saving, all from other runs.
#[derive(Clone, Copy)]
struct Nearest {
    up: [f32; FAMILIES],
    tip: [f32; FAMILIES],
}

impl Nearest {
    /// `d_up / d_tip`, the references of family `skip` (upright and saving) left out.
    fn score(&self, skip: Option<usize>) -> f64 {
        let min = |v: &[f32; FAMILIES]| {
            (0..FAMILIES)
                .filter(|&f| Some(f) != skip)
                .map(|f| v[f])
                .fold(f32::INFINITY, f32::min)
        };
        f64::from(min(&self.up).sqrt()) / f64::from(min(&self.tip).sqrt()).max(1e-9)
    }
}

/// The nearest distances of every 2nd sample of run `r` (`None` where it has no descriptor,
/// and at odd samples), against `refs` of other runs.
fn nearest(runs: &[Run], r: usize, refs: &[Reference], scale: &[f32; D]) -> Vec<Option<Nearest>> {
    let run = &runs[r];
    (0..run.desc.len())
        .map(|i| {
            if i % 2 == 1 {
                return None;
            }
            let q = standardise(run.desc[i].as_ref()?, scale);
            let mut n = Nearest {
                up: [f32::INFINITY; FAMILIES],
                tip: [f32::INFINITY; FAMILIES],
            };
            for x in refs.iter().filter(|x| x.run != r) {
                let d = dist2(&q, &x.d);
                let v = if x.saving { &mut n.tip } else { &mut n.up };
                v[x.family] = v[x.family].min(d);
            }
            Some(n)
        })
        .collect()
}

fn scores(near: &[Option<Nearest>], skip: Option<usize>) -> Vec<Option<f64>> {
    near.iter().map(|n| n.map(|n| n.score(skip))).collect()
}

fn standardise(d: &[f32; D], scale: &[f32; D]) -> [f32; D] {
    let mut out = [0.0; D];
    for ((o, v), s) in out.iter_mut().zip(d).zip(scale) {
        *o = v * s;
    }
    out
}

/// The first alarm at thresholds where 0, 1 and 2 upright runs alarm, over `judged` runs
/// whose scores are given; prints one line per threshold.
fn judge(
    what: &str,
    runs: &[Run],
    judged: &[usize],
    scored: &[Vec<Option<f64>>],
    thresholds: [f64; 3],
) {
    for (k, thr) in thresholds.iter().enumerate() {
        let (mut alarmed, mut upright, mut saved, mut early_n, mut tipping) = (0, 0, 0, 0, 0);
        for (&r, s) in judged.iter().zip(scored) {
            let run = &runs[r];
            let first = s.iter().position(|v| v.is_some_and(|v| v > *thr));
            if run.tips() {
                tipping += 1;
                if let Some(i) = first {
                    let early = !run.open(i);
                    saved += usize::from(run.saves(i) && !early);
                    early_n += usize::from(early);
                }
            } else {
                upright += 1;
                alarmed += usize::from(first.is_some());
            }
        }
        println!(
            "{what}, first alarm above the upright runs' peak number {}: {alarmed} of {upright} \
             upright runs alarmed, {saved} of {tipping} tipping runs saved ({early_n} alarmed \
             before their window opened)",
            k + 1
        );
    }
}

/// Each upright run's peak score, highest first: the thresholds at 0, 1 and 2 alarms.
fn thresholds(runs: &[Run], judged: &[usize], scored: &[Vec<Option<f64>>]) -> [f64; 3] {
    let mut peaks: Vec<f64> = judged
        .iter()
        .zip(scored)
        .filter(|(r, _)| !runs[**r].tips())
        .map(|(_, s)| s.iter().flatten().fold(f64::NEG_INFINITY, |a, &b| a.max(b)))
        .collect();
    peaks.sort_by(|a, b| b.total_cmp(a));
    let at = |k: usize| peaks.get(k).copied().unwrap_or(f64::NEG_INFINITY);
    [at(0), at(1), at(2)]
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let profile = RoverProfile::asguard().stopping;
    let entries = closed_loop_train_dataset();
    let start = std::time::Instant::now();
    let runs: Vec<Run> = parallel_map(&entries, threads, |e| {
        let window = stop_window(e, &profile).expect("stop window");
        let trial = simulate(&e.scenario, e.seed).expect("simulate");
        let samples = trial.samples();
        Run {
            name: format!("{} seed {}", e.scenario.name, e.seed),
            family: e.scenario.family.clone(),
            window,
            stamps_s: trial.stamps_ns().iter().map(|&n| n as f64 * 1e-9).collect(),
            desc: (0..samples.len()).map(|i| describe(samples, i)).collect(),
        }
    });
    // Each axis standardised over every descriptor of every run (its short and long blocks
    // alike).
    let mut scale = [1.0f32; D];
    for k in 0..6 {
        let vals = || {
            runs.iter()
                .flat_map(|r| r.desc.iter().flatten())
                .flat_map(move |d| d[k * 2 * BLOCKS..(k + 1) * 2 * BLOCKS].iter().copied())
        };
        let n = vals().count() as f64;
        let mean = vals().map(f64::from).sum::<f64>() / n;
        let var = vals().map(|v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n;
        let s = 1.0 / var.sqrt().max(1e-9) as f32;
        scale[k * 2 * BLOCKS..(k + 1) * 2 * BLOCKS].fill(s);
    }
    let mut refs = Vec::new();
    for (r, run) in runs.iter().enumerate() {
        for (i, d) in run.desc.iter().enumerate() {
            let Some(d) = d else { continue };
            // A saving moment before the window opens reads as its twin's (by the window's
            // definition): no detector can act on it, so it is no reference.
            let saving = run.tips() && run.saves(i) && run.open(i);
            if saving || (!run.tips() && i % 5 == 0) {
                refs.push(Reference {
                    run: r,
                    family: family_index(run.family.as_deref()),
                    saving,
                    d: standardise(d, &scale),
                });
            }
        }
    }
    println!(
        "{} training runs ({} tip without a supervisor); {} upright and {} saving references; \
         simulated in {:.0} s",
        runs.len(),
        runs.iter().filter(|r| r.tips()).count(),
        refs.iter().filter(|x| !x.saving).count(),
        refs.iter().filter(|x| x.saving).count(),
        start.elapsed().as_secs_f64()
    );
    let all: Vec<usize> = (0..runs.len()).collect();
    let near: Vec<Vec<Option<Nearest>>> =
        parallel_map(&all, threads, |&r| nearest(&runs, r, &refs, &scale));
    let scored: Vec<Vec<Option<f64>>> = near.iter().map(|n| scores(n, None)).collect();
    let thr = thresholds(&runs, &all, &scored);
    println!("thresholds (the upright runs' three highest peaks): {thr:.3?}");
    judge("all runs", &runs, &all, &scored, thr);
    // Each tipping run's best in-range score, against the threshold, and the upright runs
    // that set it.
    let mut peaks: Vec<(f64, &str)> = all
        .iter()
        .zip(&scored)
        .filter(|(r, _)| !runs[**r].tips())
        .map(|(r, s)| {
            let peak = s.iter().flatten().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
            (peak, runs[*r].name.as_str())
        })
        .collect();
    peaks.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (p, name) in peaks.iter().take(5) {
        println!("  upright peak {p:.3}: {name}");
    }
    for (r, s) in all.iter().zip(&scored).filter(|(r, _)| runs[**r].tips()) {
        let run = &runs[*r];
        let best = (0..s.len())
            .filter(|&i| run.saves(i) && run.open(i))
            .filter_map(|i| s[i])
            .fold(f64::NEG_INFINITY, f64::max);
        println!(
            "  {}: best in its saving ranges {best:.3} ({:+.3} to the threshold)",
            run.name,
            best - thr[0]
        );
    }
    for family in DYNAMIC_FAMILIES {
        let inside: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&r| runs[r].family.as_deref() == Some(*family))
            .collect();
        let others: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&r| runs[r].family.as_deref() != Some(*family))
            .collect();
        // As a detector built without this family: its runs (upright and saving) out of the
        // references, the threshold from the other families' upright runs.
        let skip = Some(family_index(Some(family)));
        let score = |judged: &[usize]| -> Vec<Vec<Option<f64>>> {
            judged.iter().map(|&r| scores(&near[r], skip)).collect()
        };
        let thr = thresholds(&runs, &others, &score(&others));
        judge(
            &format!("left out {family} (the others' thresholds)"),
            &runs,
            &inside,
            &score(&inside),
            thr,
        );
    }
    println!("{:.0} s in all", start.elapsed().as_secs_f64());
}
