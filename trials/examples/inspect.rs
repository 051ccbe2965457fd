//! Loads trial files or folders (either layout) and prints, per trial: samples, duration,
//! detected rate and gaps, label counts and events; then the total and the load time.
//!
//! `cargo run --release -p tipguard-trials --example inspect -- PATH...`
//! (a PATH is a CSV file, a folder of CSV files, or the BorealTC root).

use std::path::{Path, PathBuf};
use std::time::Instant;

use tipguard_trials::{Events, Label, Trial, borealtc_files, csv_files};

fn files(path: &Path) -> Vec<PathBuf> {
    if path.is_file() {
        return vec![path.to_owned()];
    }
    let direct = csv_files(path).unwrap_or_default();
    if direct.is_empty() {
        borealtc_files(path).unwrap_or_default()
    } else {
        direct
    }
}

fn main() {
    let paths: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let t0 = Instant::now();
    let (mut trials, mut samples) = (0usize, 0usize);
    for f in paths.iter().flat_map(|p| files(p)) {
        let trial = match Trial::load_any(&f) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        };
        let rate = trial.sample_rate();
        let mut line = format!(
            "{:40} {:7} samples {:7.1} s {:6.1} Hz {} gaps",
            trial.meta().name,
            trial.len(),
            trial.duration_ns() as f64 * 1e-9,
            rate.hz(),
            rate.gaps
        );
        if let (Some(labels), Some(ev)) = (trial.labels(), Events::from_trial(&trial)) {
            let count = |l: Label| labels.iter().filter(|&&x| x == l).count();
            let s = |ns: u64| ns as f64 * 1e-9;
            line += &format!(
                "  normal {} slip {} risk {} tipped {}  onsets {:?} pnr {:?}",
                count(Label::Normal),
                count(Label::Slip),
                count(Label::TipOverRisk),
                count(Label::TippedOver),
                ev.risk_onsets
                    .iter()
                    .map(|o| s(o.stamp_ns))
                    .collect::<Vec<_>>(),
                ev.point_of_no_return.map(|o| s(o.stamp_ns)),
            );
        }
        println!("{line}");
        trials += 1;
        samples += trial.len();
    }
    println!(
        "{trials} trials, {samples} samples, loaded in {:.2} s",
        t0.elapsed().as_secs_f64()
    );
}
