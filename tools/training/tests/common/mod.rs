//! Synthetic trials for the training tests: smooth IMU-like signals, written as trial files.

// Each test binary uses a part of this module.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use tipguard_trials::{Label, Trial, TrialMeta};

/// A fresh, empty folder under the system temp folder, unique per test and process.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tipguard-training-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `n` samples at 100 Hz of phase-shifted sines (a spoke gait) plus a little deterministic
/// noise; `labels` if given.
pub fn trial(name: &str, n: usize, seed: u64, labels: Option<Vec<Label>>) -> Trial {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 - 0.5
    };
    let samples = (0..n)
        .map(|i| {
            let t = i as f32 * 0.01 + seed as f32;
            let gait = (t * 8.0).sin();
            [
                0.3 * gait + 0.05 * noise(),
                0.2 * (t * 3.0).cos() + 0.05 * noise(),
                9.81 + 0.8 * gait.abs() + 0.05 * noise(),
                0.1 * (t * 8.0 + 1.0).sin() + 0.01 * noise(),
                0.2 * (t * 8.0 + 2.0).sin() + 0.01 * noise(),
                0.05 * (t * 2.0).sin() + 0.01 * noise(),
            ]
        })
        .collect();
    let stamps = (0..n as u64).map(|i| i * 10_000_000).collect();
    Trial::new(TrialMeta::named(name), stamps, samples, labels, None).unwrap()
}

/// Writes `trial` as `<dir>/<name>.csv` (+ sidecar) and returns the CSV path.
pub fn write(dir: &Path, trial: &Trial) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let p = dir.join(format!("{}.csv", trial.meta().name));
    trial.write(&p).unwrap();
    p
}

/// A dataset folder in the simulator's layout: `train/` with `n_train` trials, `test/` with
/// `n_test`, each `len` samples.
pub fn dataset(name: &str, n_train: usize, n_test: usize, len: usize) -> PathBuf {
    let d = temp_dir(name);
    for i in 0..n_train {
        write(
            &d.join("train"),
            &trial(&format!("train_{i}"), len, i as u64, None),
        );
    }
    for i in 0..n_test {
        write(
            &d.join("test"),
            &trial(&format!("test_{i}"), len, 100 + i as u64, None),
        );
    }
    d
}
