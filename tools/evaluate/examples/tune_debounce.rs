//! Measures the learned detector's debounce settings on real tick traces: for each level,
//! every candidate (k axes, n of m forecasts, severity) alone, with the tilt guard off, gives
//! its false alarms per hour of normal driving and its detections and lead times on the risk
//! episodes. One supervisor tick per sample is run once; every candidate replays the policy on
//! the recorded inputs (`replay_policy`), so a grid of hundreds takes seconds.
//!
//! ```text
//! cargo run --release -p tipguard-evaluate --example tune_debounce -- MODEL.json POLICY.toml DIR...
//! ```
//!
//! DIR: folders of trials (a dataset split; labelled trials give both false alarms and
//! detections, unlabelled ones false alarms only). The model's calibrated thresholds replace
//! the policy's, as `tipguard evaluate` does.

use tipguard_evaluate::replay_policy;
use tipguard_policies::DebounceConfig;
use tipguard_trials::Trial;

mod common;
use common::Setup;

/// One candidate's result: false alarms per hour, detections, median lead, the setting.
struct Row {
    fa_per_hour: f64,
    detected: usize,
    episodes: usize,
    median_lead_s: Option<f64>,
    setting: DebounceConfig,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let setup = Setup::from_args("tune_debounce")?;
    let base = &setup.base;
    let samples: usize = setup.trials.iter().map(Trial::len).sum();
    println!(
        "{} trials, {samples} samples; learned detector alone (tilt guard off), one level at a time",
        setup.trials.len()
    );

    let windows = [(1, 1), (2, 3), (3, 5), (5, 8), (8, 12), (12, 20), (20, 32)];
    for (k_level, name) in ["warning", "slow_down", "emergency_stop"]
        .iter()
        .enumerate()
    {
        let mut rows = Vec::new();
        for k_axes in 1..=4u32 {
            for &(n_ticks, m_ticks) in &windows {
                for severity in [1.0, 1.5, 2.0, 3.0, 5.0] {
                    let setting = DebounceConfig {
                        enabled: true,
                        k_axes,
                        n_ticks,
                        m_ticks,
                        severity,
                    };
                    let mut cfg = base.clone();
                    cfg.tilt.enabled = false;
                    let d = &mut cfg.detector;
                    for (i, level) in [&mut d.warning, &mut d.slow_down, &mut d.emergency_stop]
                        .into_iter()
                        .enumerate()
                    {
                        if i == k_level {
                            *level = setting;
                        } else {
                            level.enabled = false;
                        }
                    }
                    let s = setup.summarise(|_, trace| {
                        Ok(replay_policy(&cfg, trace.shape, &trace.inputs)?)
                    })?;
                    let l = &s.levels[k_level];
                    rows.push(Row {
                        fa_per_hour: l.false_alarms_per_hour,
                        detected: l.detected,
                        episodes: s.risk_episodes,
                        median_lead_s: l.median_lead_s,
                        setting,
                    });
                }
            }
        }
        rows.sort_by(|a, b| {
            a.fa_per_hour
                .total_cmp(&b.fa_per_hour)
                .then(b.detected.cmp(&a.detected))
                .then(
                    b.median_lead_s
                        .unwrap_or(0.0)
                        .total_cmp(&a.median_lead_s.unwrap_or(0.0)),
                )
        });
        // The Pareto front: each row detects more than every row with fewer false alarms.
        let mut best = 0;
        let front: Vec<&Row> = rows
            .iter()
            .filter(|r| {
                let better = r.detected > best;
                best = best.max(r.detected);
                better
            })
            .collect();
        println!("\n{name}: the Pareto front of false alarms against detections");
        println!(
            "{:>8} {:>9} {:>9}  k   n/m  severity",
            "FA/h", "detected", "median s"
        );
        for r in front {
            let s = r.setting;
            println!(
                "{:>8.2} {:>5}/{:<3} {:>9} {:>2} {:>3}/{:<3} {:>5.1}",
                r.fa_per_hour,
                r.detected,
                r.episodes,
                r.median_lead_s.map_or("-".into(), |v| format!("{v:.2}")),
                s.k_axes,
                s.n_ticks,
                s.m_ticks,
                s.severity
            );
        }
    }
    Ok(())
}
